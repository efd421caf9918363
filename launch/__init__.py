"""The ``swarm`` command and the launcher. Every ``swarm`` process enters through this package,
so it points numba's kernel cache at the user's cache directory first (launch/kernel_cache.py)."""

from launch.kernel_cache import use_user_cache

use_user_cache()
