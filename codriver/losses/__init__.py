"""codriver.losses."""
