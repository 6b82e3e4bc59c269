"""railstab: stability of railway vehicles described by Lagrange equations of the first kind.

Pipeline: model file -> :func:`load_model` (validated :class:`Model`, :mod:`railstab.model`) ->
:func:`assemble` (:class:`SystemMatrices` M, B, C, F, K, L from the element laws of
:mod:`railstab.mechanics`) -> :func:`formulate` (state matrices A(V), ``projector`` or
``nullspace``, :mod:`railstab.linear`) -> analyses (:mod:`railstab.analysis`): :func:`modes`
(:class:`ModalAnalysis`: eigenvalues, kinds, shapes, labels, verdict), :func:`critical_speed`,
:func:`sweep` (tracked modes over speed), :func:`spectrum`; many points at once in
:mod:`railstab.study`; tables, JSON and CSV in :mod:`railstab.report`.
"""

from importlib import import_module

#: Public name -> the module that defines it (imported when the name is first used, so that the
#: command line loads only what a command needs).
_WHERE = {
    "CriticalSpeed": "analysis.critical", "CriticalSpeedSolver": "analysis.critical",
    "critical_speed": "analysis.critical", "ModalAnalysis": "analysis.modal", "Mode": "analysis.modal",
    "modes": "analysis.modal", "Spectrum": "analysis.spectra", "spectrum": "analysis.spectra",
    "Sweep": "analysis.tracking", "sweep": "analysis.tracking", "ModelError": "errors",
    "RailstabError": "errors", "RailstabWarning": "errors", "RequestError": "errors",
    "Formulation": "linear.formulation", "formulate": "linear.formulation",
    "SystemMatrices": "mechanics.assembly", "assemble": "mechanics.assembly",
    "hertz_contact": "mechanics.contact.creep", "kalker_coefficients": "mechanics.contact.creep",
    "Model": "model", "bundled_models": "model", "load_model": "model", "model_from_dict": "model",
}


def __getattr__(name: str):
    if name in _WHERE:
        value = getattr(import_module(f".{_WHERE[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'railstab' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_WHERE))


from .version import __version__  # noqa: E402,F401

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
