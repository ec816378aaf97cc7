"""An example meshmark plugin (``docs/plugins.md``): ``example_radial`` and ``example_jitter``."""
