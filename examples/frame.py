"""One frame of render_mode="rgb_array", saved as a picture: `python examples/frame.py frame.png`.

pursuit (red) chases scripted (blue) on the pursued scenario; the frame is taken after 25 seconds.
"""

import sys

from PIL import Image

import duel
from duel.plugins import load_agent

out = sys.argv[1] if len(sys.argv) > 1 else "frame.png"
env = duel.parallel_env("pursued", render_mode="rgb_array")
red, blue = load_agent("pursuit"), load_agent("scripted")  # pursuit keeps no state; scripted is reset per game
blue.reset("blue", 7)
obs, infos = env.reset(seed=7)
for _ in range(250):
    obs, rewards, terminations, truncations, infos = env.step(
        {"red": red.act(obs["red"], infos["red"]), "blue": blue.act(obs["blue"], infos["blue"])}
    )
    if not env.agents:
        break
Image.fromarray(env.render()).save(out)
print(out)
