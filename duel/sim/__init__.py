"""The game, once: kinematics (eq. 4), geometry (eq. 1-3), the zone and outcomes (eq. 5), the compiled core over n games, scenarios and the option rewards."""
