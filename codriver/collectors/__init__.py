"""codriver.collectors."""
