"""A plugin module that does not import (tests/test_plugins.py)."""
import numpy as np  # noqa: F401

raise ImportError("this plugin needs a package that is not installed")
