"""dacsac_trainer package."""
