"""codriver.eval."""
