"""Deprecated old name of the private module ``_errors``: use :mod:`distoxcal.store`.

Deprecated: import the public names from :mod:`distoxcal.store` (the layering test refuses new
imports of this module outside the store).
"""

from distoxcal.store._errors import *  # noqa: F403
from distoxcal.store._errors import __all__  # noqa: F401
