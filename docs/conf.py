"""Sphinx configuration of the sandshape documentation.

Build with ``sphinx-build -W -b html docs docs/_build/html`` (the ``docs`` extra installs what it
needs). The gallery in ``examples/gallery/`` is executed on every build, so a broken example
breaks the build.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # the gallery runs headless; sandshape.viz draws on Agg canvases anyway

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # gallery_scraper

import types  # noqa: E402

# ``python -m sandshape`` runs the CLI on import; autosummary imports every submodule to list
# it, so stand in a mock for ``sandshape.__main__`` (autosummary skips mocked modules).
_main = types.ModuleType("sandshape.__main__")
_main.__sphinx_mock__ = True
sys.modules.setdefault("sandshape.__main__", _main)

import sandshape  # noqa: E402

project = "sandshape"
author = "the sandshape developers"
copyright = "the sandshape developers"  # noqa: A001
release = sandshape.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.intersphinx",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "**/README.md", "Thumbs.db", ".DS_Store"]
templates_path = ["_templates"]

# -- MyST ---------------------------------------------------------------------------------------
myst_enable_extensions = ["colon_fence", "dollarmath", "deflist"]
myst_heading_anchors = 3

# -- API reference ------------------------------------------------------------------------------
# The API pages are generated from the package on every build (autosummary, recursive), so a
# module that is added, moved or removed needs no edit here.
autosummary_generate = True


def _shadowed_modules(package: types.ModuleType) -> list[str]:
    """Submodules that their package's ``__init__`` hides behind a same-named attribute (e.g.
    ``sandshape.sim.relax``, the module, behind the function ``relax``). Autosummary resolves
    such a name to the attribute and finds no members; the module template then lets autodoc
    list them, so they are in the reference too."""
    import importlib
    import pkgutil

    shadowed: list[str] = []
    for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
        parent_name, _, leaf = info.name.rpartition(".")
        if leaf.startswith("_"):
            continue
        parent = importlib.import_module(parent_name)
        attribute = getattr(parent, leaf, None)
        if attribute is not None and not isinstance(attribute, types.ModuleType):
            shadowed.append(info.name)
    return shadowed


autosummary_context = {"shadowed_modules": _shadowed_modules(sandshape)}
autosummary_imported_members = False
autodoc_default_options = {"show-inheritance": True}  # members: listed by the templates
autodoc_typehints = "none"  # numpydoc's Parameters sections carry the types and the units
autodoc_member_order = "bysource"
numpydoc_show_class_members = False  # the class template lists the members itself
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()

# -- intersphinx --------------------------------------------------------------------------------
# Links into NumPy, Gymnasium and Stable-Baselines3. Their inventories are fetched over the
# network, which a sandboxed or offline build does not have; a failed fetch is a warning, and
# -W would turn it into an error. So the mapping is used only when SANDSHAPE_DOCS_INTERSPHINX=1
# is set (an online build); offline, references to those projects render as plain code.
intersphinx_mapping = {
    "python": ("https://docs.python.org/3", None),
    "numpy": ("https://numpy.org/doc/stable/", None),
    "gymnasium": ("https://gymnasium.farama.org/", None),
    "stable_baselines3": ("https://stable-baselines3.readthedocs.io/en/master/", None),
}
if os.environ.get("SANDSHAPE_DOCS_INTERSPHINX") != "1":
    intersphinx_mapping = {}
intersphinx_timeout = 10

# -- gallery ------------------------------------------------------------------------------------
sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples" / "gallery"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "image_scrapers": ("gallery_scraper",),  # docs/gallery_scraper.py: figures without pyplot
    "abort_on_example_error": True,
    "only_warn_on_example_error": False,
    "remove_config_comments": True,
    "download_all_examples": False,
    "reset_modules": (),
    "within_subsection_order": "FileNameSortKey",
}

# -- HTML ---------------------------------------------------------------------------------------
html_theme = "furo"
html_title = f"sandshape {release}"
html_static_path: list[str] = []
