"""codriver.envs."""
