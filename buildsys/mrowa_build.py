"""The package's build backend: setuptools' own, less one note that does not apply here.

An editable install of a package whose `package-dir` maps several folders (ours maps
firmware/, bus/, plant/, host/, tools/ under `mrowa`) makes setuptools print "Editable
installation ... be careful with folders in your working directory with the same name
as your package". Our working directory's `mrowa/` *is* the package's source, and its
subpackages resolve to the same files from any directory (tests/test_install.py), so the
note is noise on every `make` of a fresh clone. It is silenced here, by its category and
text alone, in the editable hook alone; every other warning comes through.
"""

import warnings

from setuptools import build_meta as _setuptools
from setuptools.build_meta import *  # noqa: F401,F403  (the PEP 517/660 hooks, unchanged)
from setuptools.warnings import InformationOnly


def build_editable(wheel_directory, config_settings=None, metadata_directory=None):
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"\s*Editable installation\.",
                                category=InformationOnly)
        return _setuptools.build_editable(wheel_directory, config_settings, metadata_directory)
