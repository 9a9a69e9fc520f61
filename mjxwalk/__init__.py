"""mjxwalk: end-to-end vectorised deep Q-learning for a simulated Atlas humanoid in MuJoCo MJX."""

import contextlib as _contextlib
import io as _io
import os as _os

# XLA:CPU logs an error-level line for every program it loads from the persistent compilation
# cache ("Target machine feature +prefer-no-gather is not supported", a tuning flag, not a
# missing CPU feature). Keep the C++ log quiet unless the user asked otherwise; Python exceptions
# still show.
_os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

# mujoco.mjx prints "Failed to import warp: ..." to stdout when the optional Warp backend is not
# installed. The JAX backend needs nothing from it, so import it once here with that noise dropped.
with _contextlib.redirect_stdout(_io.StringIO()):
    import mujoco.mjx  # noqa: F401

__version__ = "0.1.0"
