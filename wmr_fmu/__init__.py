"""wmr-fmu: wheeled mobile robot models as FMI co-simulation components."""

__version__ = "0.1.0"


def user_cache():
    """wmr-fmu's per-user cache folder: ``$XDG_CACHE_HOME/wmr-fmu`` (default ``~/.cache/wmr-fmu``)."""
    import os
    from pathlib import Path
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "wmr-fmu"
