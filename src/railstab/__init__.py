"""railstab: stability of railway vehicles described by Lagrange equations of the first kind.

Pipeline: model file -> :func:`load_model` (validated :class:`Model`) ->
:func:`assemble` (:class:`SystemMatrices` M, B, C, F, K, L) -> :func:`formulate`
(state matrix A(V), ``projector`` or ``nullspace``) -> :func:`modes`
(:class:`ModalAnalysis`: eigenvalues, kinds, shapes, labels, verdict),
:func:`critical_speed` and :func:`sweep` (tracked modes over speed).
"""

from .mechanics.assembly import SystemMatrices, assemble, point_jacobian
from .mechanics.contact.creep import hertz_contact, kalker_coefficients
from .errors import ModelError, RailstabError, RailstabWarning, RequestError
from .linear.formulation import Formulation, formulate
from .model import Model, bundled_models, load_model, model_from_dict
from .analysis.critical.search import CriticalSpeed, CriticalSpeedSolver, critical_speed
from .analysis.modal import ModalAnalysis, Mode, modes
from .analysis.spectrum import Spectrum, spectrum
from .analysis.tracking import Sweep, sweep

__version__ = "0.1.0"

__all__ = [
    "CriticalSpeed",
    "CriticalSpeedSolver",
    "Spectrum",
    "Sweep",
    "critical_speed",
    "spectrum",
    "sweep",
    "Formulation",
    "ModalAnalysis",
    "Mode",
    "Model",
    "ModelError",
    "RailstabError",
    "RailstabWarning",
    "RequestError",
    "SystemMatrices",
    "assemble",
    "bundled_models",
    "formulate",
    "hertz_contact",
    "kalker_coefficients",
    "load_model",
    "model_from_dict",
    "modes",
    "point_jacobian",
]
