"""railstab: stability of railway vehicles described by Lagrange equations of the first kind.

Pipeline: model file -> :func:`load_model` (validated :class:`Model`, :mod:`railstab.model`) ->
:func:`assemble` (:class:`SystemMatrices` M, B, C, F, K, L from the element laws of
:mod:`railstab.mechanics`) -> :func:`formulate` (state matrices A(V), ``projector`` or
``nullspace``, :mod:`railstab.linear`) -> analyses (:mod:`railstab.analysis`): :func:`modes`
(:class:`ModalAnalysis`: eigenvalues, kinds, shapes, labels, verdict), :func:`critical_speed`,
:func:`sweep` (tracked modes over speed), :func:`spectrum`; many points at once in
:mod:`railstab.study`; tables, JSON and CSV in :mod:`railstab.report`.
"""

from .analysis.critical import CriticalSpeed, CriticalSpeedSolver, critical_speed
from .analysis.modal import ModalAnalysis, Mode, modes
from .analysis.spectra import Spectrum, spectrum
from .analysis.tracking import Sweep, sweep
from .errors import ModelError, RailstabError, RailstabWarning, RequestError
from .linear.formulation import Formulation, formulate
from .mechanics.assembly import SystemMatrices, assemble
from .mechanics.contact.creep import hertz_contact, kalker_coefficients
from .model import Model, bundled_models, load_model, model_from_dict

__version__ = "0.1.0"

__all__ = [
    "CriticalSpeed",
    "CriticalSpeedSolver",
    "Formulation",
    "ModalAnalysis",
    "Mode",
    "Model",
    "ModelError",
    "RailstabError",
    "RailstabWarning",
    "RequestError",
    "Spectrum",
    "Sweep",
    "SystemMatrices",
    "assemble",
    "bundled_models",
    "critical_speed",
    "formulate",
    "hertz_contact",
    "kalker_coefficients",
    "load_model",
    "model_from_dict",
    "modes",
    "spectrum",
    "sweep",
]
