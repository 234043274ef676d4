"""Launch and parameter files of dacsac (see launch/ and config/); no Python API."""
