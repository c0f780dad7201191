"""mckibben_biped: a planar hydraulic biped on variable-recruitment McKibben bundles.

The repository's top-level folders install as subpackages of this one
(`mckibben_biped.actuators`, `.robot`, `.gaits`, `.mjcf`, `.tools`).

Data: the OpenSim Gait10dof18musc subject01 walking trial ships in
`mckibben_biped/gaits/data/opensim-walk-subject01/` under CC BY 3.0; credit Delp, Loan,
Hoy, Zajac, Topp, Rosen, Thelen, Anderson, Seth and the OpenSim project.
"""
from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("mckibben-biped")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"
