"""Deprecated old name of the private module ``_calibrations``: use :mod:`distoxcal.store`.

Deprecated: import the public names from :mod:`distoxcal.store` (the layering test refuses new
imports of this module outside the store).
"""

from distoxcal.store._calibrations import *  # noqa: F403
from distoxcal.store._calibrations import __all__  # noqa: F401
