"""What leaves the process: Rerun recordings, Tacview ACMI, pictures, and the atomic writes they all go through."""
