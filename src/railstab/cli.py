"""The ``railstab`` command: a thin layer over the Python API.

Exit status: 0 done (whatever the verdict), 2 bad input or usage (a message
naming the file, the key and what was expected; no traceback), 1 internal error.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import warnings

from .version import __version__
from .errors import ModelError, RailstabError, RailstabWarning, RequestError

DEFAULT_MODEL = "paper-18-100"
DEFAULT_RANGE = "1 m/s:100 m/s"
EXIT_OK, EXIT_INTERNAL, EXIT_USAGE = 0, 1, 2
#: --fail-on-unstable: the verdict is unstable (or the critical speed below --fail-below).
EXIT_UNSTABLE = 3


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors: usage + message, exit 2
        self.print_usage(sys.stderr)
        raise SystemExit(_fail(f"{message}"))


#: ASCII for the symbols of the tables, on a terminal that cannot show them (LANG=C, PYTHONIOENCODING=ascii).
_ASCII = str.maketrans({"±": "+-", "γ": "gamma", "θ": "theta", "λ": "lambda", "ψ": "psi", "φ": "phi", "µ": "u",
                        "—": "-", "–": "-", "…": "...", "×": "x", "²": "^2", "·": "*", "≤": "<=", "≥": ">=",
                        "°": "deg", "′": "'"})


#: Control characters (C0 but newline and tab, DEL, C1) shown as escapes: text from a model file or
#: the command line (a label, a description, a message quoting a value) can never move the cursor,
#: recolour the terminal or set its title.
_CONTROLS = {c: f"\\x{c:02x}" for c in [*range(0x00, 0x09), *range(0x0b, 0x20), 0x7f, *range(0x80, 0xa0)]}


class _Closed:
    """Stands for a standard stream the caller closed: writing to it is an error (stderr: a no-op)."""

    def __init__(self, name: str):
        self.name = name

    def write(self, text: str) -> int:
        if self.name == "stdout":
            import errno

            raise _StdoutClosed(errno.EBADF, "standard output is closed")
        return len(text)

    def flush(self) -> None:
        pass

    def isatty(self) -> bool:
        return False


class _SafeStream:
    """A text stream that escapes control characters (:data:`_CONTROLS`) and, where its encoding
    cannot show the tables' symbols, writes them in ASCII words (the rest replaced).  A failed
    write to standard output raises :class:`_StdoutClosed` (told apart from other files' errors)."""

    def __init__(self, stream, encoding: str | None, stdout: bool = False):
        self._stream, self._encoding, self._stdout = stream, encoding, stdout

    def write(self, text: str) -> int:
        safe = text.translate(_CONTROLS)
        if self._encoding is not None:
            safe = safe.translate(_ASCII).encode(self._encoding, "replace").decode(self._encoding)
        if not self._stdout:
            return self._stream.write(safe)
        try:
            return self._stream.write(safe)
        except BrokenPipeError:
            raise
        except OSError as exc:
            raise _StdoutClosed(exc.errno, exc.strerror or str(exc)) from None

    def flush(self) -> None:
        if not self._stdout:
            return self._stream.flush()
        try:
            self._stream.flush()
        except BrokenPipeError:
            raise
        except OSError as exc:
            raise _StdoutClosed(exc.errno, exc.strerror or str(exc)) from None

    def write_control(self, text: str) -> int:
        """Write the program's own control characters (a progress bar's carriage return) as they are."""
        return self._stream.write(text)

    def __getattr__(self, name):            # flush, isatty, fileno, ... of the stream itself
        return getattr(self._stream, name)


def _plain_streams() -> dict:
    """Replace sys.stdout and sys.stderr by safe ones (:class:`_SafeStream`), transliterating where
    their encoding cannot show the tables' symbols; the replaced ones, to restore."""
    old = {}
    for name in ("stdout", "stderr"):
        stream = getattr(sys, name)
        if stream is None:                 # closed by the caller (">&-")
            old[name] = stream
            setattr(sys, name, _SafeStream(_Closed(name), None, stdout=name == "stdout"))
            continue
        encoding = getattr(stream, "encoding", None) or "ascii"
        try:
            "±γ—".encode(encoding)
            fallback = None
        except (UnicodeEncodeError, LookupError):
            fallback = encoding if _known(encoding) else "ascii"
        old[name] = stream
        setattr(sys, name, _SafeStream(stream, fallback, stdout=name == "stdout"))
    return old


def _known(encoding: str) -> bool:
    import codecs

    try:
        codecs.lookup(encoding)
        return True
    except LookupError:
        return False


def _threads(n: int | None):
    """Limit BLAS/LAPACK to ``n`` threads for the command: by the environment when NumPy is not loaded
    yet (nothing to pay), else with threadpoolctl."""
    import contextlib

    if n is None:
        return contextlib.nullcontext()
    if n < 1:
        raise RequestError(f"--threads: expected 1 or more, got {n}")
    if "numpy" not in sys.modules:
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS"):
            os.environ[var] = str(n)
        return contextlib.nullcontext()
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=n, user_api="blas")


def _fail(message: str) -> int:
    print(f"railstab: error: {message}", file=sys.stderr)
    return EXIT_USAGE


def _common(p: argparse.ArgumentParser, formats=("table", "json")) -> None:
    p.add_argument("model", nargs="?", default=None, metavar="MODEL",
                   help=f"model file or bundled model name (default: {DEFAULT_MODEL}, variant SAJ)")
    p.add_argument("--variant", help="variant of the model file; A+B applies A then B when no variant is "
                   "named so; 'none' for the file as written (the default is the file's default_variant, "
                   "SAJ for paper-18-100)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="NAME=VALUE",
                   help="override a parameter or key path, e.g. --set conicity=0.2 "
                        "--set 'connections.axlebox-*.stiffness.x=2e8' (repeatable)")
    p.add_argument("--format", choices=formats, default="table", help="output format (default table)")
    p.add_argument("--units", choices=("m/s", "km/h"), help="the speed unit of the tables (default: m/s and km/h side "
                   "by side); JSON and CSV stay SI, the JSON saying so in its 'units'")
    p.add_argument("--threads", type=_integer, default=None, metavar="N",
                   help="BLAS/LAPACK threads (default 1 for one model: on a small or busy machine more threads "
                        "make it slower, see docs/performance.md; studies: BLAS's own default, pool workers 1)")


def _integer(text: str) -> int:
    """An integer option: ASCII digits with an optional sign (no other script's digits, no '1_000')."""
    import re

    if not re.fullmatch(r"[+-]?[0-9]+", text.strip()):
        raise argparse.ArgumentTypeError(f"expected an integer (digits 0-9), got {text!r}")
    return int(text)


def _real(text: str) -> float:
    """A real option (a tolerance): one number by the strict grammar, without a unit."""
    from .units import parse_value

    try:
        value, dims = parse_value(text.strip())
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r} ({exc})") from None
    if dims is not None:
        raise argparse.ArgumentTypeError(f"expected a plain number, got {text!r}")
    return value


def _names(text: str, what: str) -> list[str]:
    """A comma-separated list of an option: no empty entry, none twice."""
    items = [t.strip() for t in text.split(",")]
    if not text.strip() or any(not t for t in items):
        raise RequestError(f"{what}: expected a comma-separated list without empty entries, got {text!r}")
    twice = sorted({t for t in items if items.count(t) > 1})
    if twice:
        raise RequestError(f"{what}: {', '.join(twice)} given twice")
    return items


def _numbers(text: str, what: str) -> list[int]:
    """A comma-separated list of mode numbers (ASCII digits)."""
    out = []
    for part in _names(text, what):
        try:
            out.append(_integer(part))
        except argparse.ArgumentTypeError:
            raise RequestError(f"{what}: expected mode numbers like 2,8, got {text!r}") from None
    return out


def _verify_arg(text: str):
    """``--verify``: a number of speeds or ``auto``."""
    if text.strip() == "auto":
        return "auto"
    try:
        return _integer(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected a number of speeds or 'auto', got {text!r}") from None


def _add_modes(sub) -> None:
    m = sub.add_parser("modes", help="eigenvalues, classification, mode shapes and the stability verdict",
                       description="Eigen-analysis at one speed (the paper's Tables 2 and 3).")
    _common(m, ("table", "json", "csv"))
    m.add_argument("--speed", help="speed, m/s or with units ('100 km/h'); default the model's")
    m.add_argument("--method", choices=("projector", "nullspace"), default="projector",
                   help="projector: the paper's Q-projected A (2n states); nullspace: q = N z (default projector)")
    m.add_argument("--shapes", nargs="?", const="least", default=None, metavar="J[,J...]",
                   help="print mode shapes (Table 3) of modes J (default: the least stable one)")
    m.add_argument("--all", action="store_true", help="list zero and spurious eigenvalues one by one")
    m.add_argument("--plot", metavar="FILE", help="plot the eigenvalues in the complex plane (png, svg, pdf)")
    m.add_argument("--fail-on-unstable", action="store_true", help="exit status 3 when the verdict is unstable "
                   "(a gate for scripts; the default exit status is 0 whatever the verdict)")


def _add_critical_speed(sub) -> None:
    cs = sub.add_parser("critical-speed", help="the lowest speed in a range at which the motion loses stability",
                        description="Critical speed: the lowest speed in --range at which a physical eigenvalue "
                                    "reaches Re p = 0 (scan, then Newton with the analytic dp/dV).")
    _common(cs)
    cs.add_argument("--range", dest="speed_range", default=DEFAULT_RANGE, metavar="VMIN:VMAX",
                    help=f"speed range, m/s or with units ('10 km/h:300 km/h'); default {DEFAULT_RANGE}")
    cs.add_argument("--tol", type=_real, default=1e-6, help="relative tolerance on the speed (default 1e-6)")
    cs.add_argument("--all", action="store_true", help="list every crossing in the range (second modes, "
                    "re-stabilisation)")
    cs.add_argument("--method", choices=("nullspace", "projector"), default="nullspace",
                    help="formulation (default nullspace: fewer states, same physical eigenvalues)")
    cs.add_argument("--verify", type=_verify_arg, default="auto", metavar="N|auto",
                    help="check max Re p on N speeds below the result (eigenvalues only) for windows of "
                         "instability too narrow for the scan (default auto: about as many as cost the "
                         "search's own eigen-analyses, 8 to 200; 0 to skip)")
    cs.add_argument("--plot", metavar="FILE", help="plot Re p against speed with the crossings (png, svg, pdf)")
    cs.add_argument("--min-damping", metavar="RATIO", help="also a damping criterion (5%% or 0.05): the speed "
                    "below which every physical mode keeps that damping")
    cs.add_argument("--fail-on-unstable", action="store_true", help="exit status 3 when the motion loses "
                    "stability in the range (a gate for scripts; the default exit status is 0)")
    cs.add_argument("--fail-below", metavar="SPEED", help="with --fail-on-unstable: exit status 3 only when the "
                    "critical speed is below SPEED (m/s or with units: the vehicle's maximum speed)")


def _add_sweep(sub) -> None:
    sw = sub.add_parser("sweep", help="all physical eigenvalues over a speed grid, modes tracked",
                        description="Speed sweep: every physical mode tracked from speed to speed "
                                    "(eigenvalue distance and MAC).")
    _common(sw, ("table", "json", "csv"))
    sw.add_argument("--range", dest="speed_range", default=DEFAULT_RANGE, metavar="VMIN:VMAX",
                    help=f"speed range, m/s or with units; default {DEFAULT_RANGE}")
    sw.add_argument("--steps", type=_integer, default=100, help="number of speeds (default 100)")
    sw.add_argument("--method", choices=("nullspace", "projector"), default="nullspace")
    sw.add_argument("--plot", metavar="FILE", help="root locus, damping and frequency against speed "
                    "(png, svg, pdf)")
    sw.add_argument("--min-damping", metavar="RATIO", help="a damping criterion (5%% or 0.05): the speed below "
                    "which every physical mode keeps it, drawn as a line on the damping plot")


def _add_compare(sub) -> None:
    cp = sub.add_parser("compare", help="variants side by side (Table 2), modes paired by MAC",
                        description="Eigenvalues of several variants side by side, physical modes paired "
                                    "with the first variant's by eigenvector similarity (MAC) and eigenvalue.")
    _common(cp)
    cp.add_argument("--variants", required=True, help="comma-separated variants, the first is the reference "
                    "(e.g. SF,SAJ,SAJ+SCX; 'none' for the file as written)")
    cp.add_argument("--speed", help="speed, m/s or with units; default the model's")
    cp.add_argument("--method", choices=("projector", "nullspace"), default="projector")
    cp.add_argument("--shapes", metavar="J[,J...]", help="mode shapes of the reference's modes J and their "
                    "counterparts, side by side (Table 3)")
    cp.add_argument("--plot", metavar="FILE", help="every variant's eigenvalues in the complex plane, paired "
                    "modes joined (png, svg, pdf)")


def _add_limit(sub) -> None:
    lm = sub.add_parser("limit", help="elastic connections of growing stiffness against rigid ones",
                        description="The stiff limit: the chosen directions of the chosen connections made "
                                    "stiffer and stiffer against the same model with them rigid.")
    _common(lm)
    lm.add_argument("--connections", default="*", metavar="PATTERN", help="connection names (* wildcards)")
    lm.add_argument("--directions", default="x,y", help="comma-separated directions (default x,y)")
    lm.add_argument("--stiffness", default="1e7:1e12", metavar="KMIN:KMAX",
                    help="stiffness range, N/m or with units (default 1e7:1e12), spaced logarithmically")
    lm.add_argument("--steps", type=_integer, default=11, help="number of stiffnesses (default 11)")
    lm.add_argument("--speed", help="speed, m/s or with units; default the model's")
    lm.add_argument("--method", choices=("projector", "nullspace"), default="projector")
    lm.add_argument("--mode", type=_integer, help="constrained mode j for the plot (default the least stable)")
    lm.add_argument("--plot", metavar="FILE", help="the paper's Fig. 2 and the eigenvalue paths (png, svg, pdf)")


def _add_study(sub) -> None:
    st = sub.add_parser("study", help="critical speeds over parameter grids or samples (resumable, parallel)",
                        description="Design study: the critical speed at every point of a parameter grid "
                                    "(--vary) or sample (--sample), written to --output as chunks finish.")
    _common(st)
    st.add_argument("--vary", action="append", default=[], metavar="NAME=START:STOP:N[:log]",
                    help="a grid axis over a parameter or key path (repeatable)")
    st.add_argument("--sample", nargs="+", default=[], metavar="'NAME~uniform(a,b)'",
                    help="sampled parameters: NAME~uniform(a,b), NAME~normal(mu,sigma), NAME~loguniform(a,b)")
    st.add_argument("--samples", type=_integer, default=256, help="number of samples (default 256)")
    st.add_argument("--design", choices=("sobol", "lhs", "random"), default="sobol",
                    help="sampling design (default sobol, scrambled)")
    st.add_argument("--seed", type=_integer, default=0, help="seed of the design (default 0)")
    st.add_argument("--indices", action="store_true", help="first-order and total Sobol' indices "
                    "(samples x (parameters + 2) evaluations; --samples a power of 2)")
    st.add_argument("--quantity", choices=("critical-speed", "damping", "nonlinear-critical-speed"),
                    default="critical-speed",
                    help="what each point computes: the critical speed in --range (default), the least "
                         "damping ratio of the oscillatory modes at --speed, or the nonlinear critical speed in "
                         "--range by --method (railstab bifurcation; seconds to minutes a point)")
    st.add_argument("--min-damping", metavar="RATIO", help="each point computes the speed below which every "
                    "physical mode keeps this damping ratio (5%% or 0.05), in --range")
    st.add_argument("--method", choices=("continuation", "brute-force", "ramp", "quasi-linear"),
                    help="--quantity nonlinear-critical-speed: the bifurcation method (default continuation)")
    st.add_argument("--coordinate", help="--quantity nonlinear-critical-speed: the amplitude's coordinate "
                    "(default: the first wheelset's y)")
    st.add_argument("--max-amplitude", metavar="LENGTH", help="--quantity nonlinear-critical-speed: the "
                    "continuation stops beyond this peak (default 20 mm)")
    st.add_argument("--speed", help="speed of --quantity damping, m/s or with units (default the model's)")
    st.add_argument("--range", dest="speed_range", default=DEFAULT_RANGE, metavar="VMIN:VMAX",
                    help=f"speed range of the critical-speed search (default {DEFAULT_RANGE})")
    st.add_argument("--tol", type=_real, default=1e-6, help="relative tolerance (default 1e-6)")
    st.add_argument("--verify", type=_verify_arg, default=0, metavar="N|auto",
                    help="also check max Re p at N speeds below each point's result (eigenvalues only): a guard "
                         "against windows of instability too narrow for the dip test, about N x 0.05 ms a point "
                         "(default 0; the critical-speed command uses 200)")
    st.add_argument("--output", metavar="FILE", help="write the points as they finish: .csv (appended chunk by "
                    "chunk), or .parquet (written at the end; chunks go to FILE.parquet.partial.csv meanwhile)")
    st.add_argument("--resume", action="store_true", help="continue an interrupted study in --output (refused "
                    "when the model file, settings or points differ; damaged rows are computed again)")
    st.add_argument("--overwrite", action="store_true", help="replace the results already in --output (without "
                    "it, and without --resume, an --output that holds results is refused)")
    st.add_argument("--workers", type=_integer, help="local processes (default: the cores, for large studies)")
    st.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask distributed cluster (tcp://host:port)")
    st.add_argument("--chunk", type=_integer, default=256, help="points per chunk (default 256)")
    st.add_argument("--plot", metavar="FILE", help="V_c against a parameter, a contour map over two, or "
                    "histogram and CDF (png, svg, pdf)")


def _add_sensitivity(sub) -> None:
    se = sub.add_parser("sensitivity", help="derivatives of the critical speed with respect to every parameter",
                        description="Sensitivity of the critical speed by implicit differentiation of "
                                    "Re p(V, theta) = 0, as elasticities, ranked.")
    _common(se)
    se.add_argument("--range", dest="speed_range", default=DEFAULT_RANGE, metavar="VMIN:VMAX")
    se.add_argument("--parameters", help="comma-separated parameter names (default: every numeric one)")
    se.add_argument("--plot", metavar="FILE", help="tornado chart of the elasticities (png, svg, pdf)")


def _add_check(sub) -> None:
    c = sub.add_parser("check", help="validate a model and summarise it (coordinates, constraints, rank)",
                       description="Validate a model file (and every variant in it) and summarise it.")
    _common(c, ("table", "json", "csv"))
    c.add_argument("--speed", help="speed to report (m/s or with units); the check itself needs none")
    c.add_argument("--method", choices=("projector", "nullspace"), default="projector",
                   help="formulation to build for the check (default projector)")


def _add_models(sub) -> None:
    ms = sub.add_parser("models", help="list the bundled models", description="List the bundled models.")
    ms.add_argument("--format", choices=("table", "json"), default="table")


def _profile_options(p) -> None:
    p.add_argument("--wheel", metavar="PROFILE", help="wheel profile: S1002, or a CSV with the header s,f (m)")
    p.add_argument("--rail", metavar="PROFILE", help="rail profile: 60E1 (UIC60), or a CSV with the header u,z (m), "
                   "uncanted")
    p.add_argument("--inclination", default="1:40", help="rail inclination towards the track centre: 1:40 "
                   "(default), 1:20, 1:N or none")
    p.add_argument("--gauge", default="1435 mm", metavar="LENGTH", help="track gauge, 14 mm below the rail tops "
                   "(default 1435 mm)")
    p.add_argument("--back-to-back", default="1360 mm", metavar="LENGTH",
                   help="distance between the backs of the flanges (default 1360 mm)")


def _add_contact(sub) -> None:
    ct = sub.add_parser("contact", help="wheel-rail contact geometry over the lateral shift (rigid contact)",
                        description="Contact geometry of a wheelset on straight track: roll, rise, contact points "
                                    "on wheels and rails, rolling radii, contact angles and the rolling-radius "
                                    "difference against the lateral shift; jumps flagged.")
    _profile_options(ct)
    ct.add_argument("--rolling-radius", default="460 mm", metavar="LENGTH", help="nominal rolling radius r0 at "
                    "the taping line (default 460 mm)")
    ct.add_argument("--shift", default="15 mm", metavar="LENGTH", help="the lateral shift runs from -SHIFT to "
                    "+SHIFT (default 15 mm)")
    ct.add_argument("--step", default="0.1 mm", metavar="LENGTH", help="step of the shift (default 0.1 mm)")
    ct.add_argument("--normal-load", metavar="FORCE", help="load of each wheel on its rail (e.g. '60 kN'): adds "
                    "Hertz's contact ellipse (a, b) and Kalker's C11, C22 at each contact point")
    ct.add_argument("--format", choices=("table", "json", "csv"), default="table", help="output format (default table)")
    ct.add_argument("--plot", metavar="FILE", help="Δr, roll and contact angle against the shift, and the contact "
                    "points on the profiles (png, svg, pdf)")


def _add_conicity(sub) -> None:
    cn = sub.add_parser("conicity", help="equivalent conicity of a rolling-radius difference function (EN 15302)",
                        description="Equivalent conicity tan γe against the amplitude of the lateral motion, by the "
                                    "integration (Klingel), harmonic or regression method of EN 15302, from a "
                                    "rolling-radius difference function Δr(y).")
    cn.add_argument("--delta-r", metavar="FILE.csv",
                    help="Δr = r_left - r_right against the lateral displacement y (positive to the left): "
                         "a CSV with the header y,delta_r, both in m (or give --wheel and --rail)")
    _profile_options(cn)
    cn.add_argument("--amplitudes", metavar="LIST", help="amplitudes, e.g. '1,2,3 mm' (a unit at the end applies "
                    "to all; bare numbers are m; default 1 to 10 mm, those the table covers)")
    cn.add_argument("--method", choices=("integration", "harmonic", "regression"), default="integration",
                    help="EN 15302 method (default integration, the standard's reference)")
    cn.add_argument("--contact-distance", default="1500 mm", metavar="LENGTH",
                    help="distance between the contact points 2 e0, for the wavelength (default 1500 mm)")
    cn.add_argument("--rolling-radius", default="460 mm", metavar="LENGTH",
                    help="nominal rolling radius r0, for the wavelength (default 460 mm)")
    cn.add_argument("--format", choices=("table", "json", "csv"), default="table", help="output format (default table)")
    cn.add_argument("--plot", metavar="FILE", help="tan γe against the amplitude, and Δr (png, svg, pdf)")


def _add_simulate(sub) -> None:
    sm = sub.add_parser("simulate", help="nonlinear time-domain simulation from a disturbance (SUNDIALS IDA)",
                        description="Integrate the nonlinear equations of motion (the element laws' forces, the "
                                    "constraints kept) at a constant speed or on a speed ramp from a disturbed "
                                    "reference state, with "
                                    "SUNDIALS IDA on the stabilized index-2 DAE or SciPy's Radau (docs/simulation.md).")
    _common(sm)
    sm.add_argument("--speed", help="speed, m/s or with units ('250 km/h'); default the model's")
    sm.add_argument("--ramp", metavar="V1:V2", help="a speed ramp from V1 at the start to V2 at the end, linear in "
                    "time ('200 km/h:300 km/h'), instead of --speed (the creep forces follow the speed)")
    sm.add_argument("--forces", action="store_true", help="add each wheelset's lateral force on the track (N) to "
                    "the output, columns WHEELSET.Y")
    sm.add_argument("--sum-y-limit", metavar="FORCE", help="the instability criterion: the limit (e.g. '30 kN') of "
                    "the sliding r.m.s. of each wheelset's lateral force on the track, band-passed f0 +- 2 Hz "
                    "about the hunting frequency (UIC 518 / EN 14363); with --window; the standard's values are "
                    "yours to give")
    sm.add_argument("--frame-acceleration-limit", metavar="ACCELERATION", help="the instability criterion on a "
                    "lateral acceleration (EN 14363's bogie frame): the limit (e.g. '4 m/s^2') of the sliding r.m.s. "
                    "of --frame's acceleration band-passed f0 +- 2 Hz; with --window; the standard's values are yours "
                    "to give")
    sm.add_argument("--frame", metavar="COORDINATE", help="the coordinate of --frame-acceleration-limit ('frame.y')")
    sm.add_argument("--window", metavar="LENGTH", help="the sliding window of the criteria, a length of track "
                    "('100 m')")
    sm.add_argument("--track-alignment", metavar="FILE.csv", help="a lateral track irregularity: a CSV of the "
                    "distance along the track and the track's lateral position ('distance [m], lateral [mm]'); "
                    "each wheelset meets it at its position plus the distance run (docs/simulation.md)")
    sm.add_argument("--duration", required=True, metavar="TIME", help="simulated time, s or with units ('5 s')")
    sm.add_argument("--initial", action="append", default=[], metavar="COORD=VALUE",
                    help="initial displacement of a coordinate ('ws1.y=5 mm', 'frame.yaw=2 mrad'; bare numbers m or "
                         "rad) or rate (\"ws1.y'=0.1 m/s\"); repeatable; the others follow from the constraints")
    sm.add_argument("--every", default="0.01 s", metavar="TIME", help="output interval (default 0.01 s)")
    sm.add_argument("--solver", choices=("ida", "radau"), default="ida",
                    help="ida: SUNDIALS IDA on the DAE (default); radau: SciPy Radau on the accelerations' ODE")
    sm.add_argument("--rtol", type=_real, default=1e-8, help="relative tolerance (default 1e-8)")
    sm.add_argument("--atol", type=_real, default=1e-10, help="absolute tolerance of the coordinates (m, rad), "
                    "their rates and the dampers' strokes (default 1e-10)")
    sm.add_argument("--jacobian", choices=("reference", "fd"), default="reference",
                    help="IDA's Newton matrix: the element-assembled one of the reference state with the "
                         "constraints' Jacobian at the current state (default), or IDA's finite differences "
                         "(fd: slower per step, better far from the reference)")
    sm.add_argument("--linear", action="store_true", help="the linearized equations (the linear analysis' matrices)")
    sm.add_argument("--output", metavar="FILE", help="the time history: CSV (t and every coordinate, s, m, rad), "
                    "written as it is computed, or .parquet (pyarrow)")
    sm.add_argument("--plot", metavar="FILE", help="the lateral displacements against time (png, svg, pdf)")


def _add_bifurcation(sub) -> None:
    bf = sub.add_parser("bifurcation", help="the nonlinear critical speed: periodic orbits continued from the Hopf "
                        "point, brute force, ramps (docs/nonlinear.md)",
                        description="The nonlinear critical speed v1 (the lowest speed at which hunting exists) and "
                                    "the bifurcation diagram: the Hopf point of the linear analysis and its kind, the "
                                    "branch of periodic orbits continued from it through its folds, and the "
                                    "industry's brute force and speed ramps (docs/nonlinear.md).")
    _common(bf)
    bf.add_argument("--range", required=True, metavar="V1:V2", help="speed range, m/s or with units "
                    "('150 km/h:400 km/h')")
    bf.add_argument("--method", default="continuation",
                    choices=("continuation", "brute-force", "ramp", "quasi-linear", "all"),
                    help="continuation (default): periodic orbits from the Hopf point; brute-force: constant-speed "
                    "runs going down from V2; ramp: one run at a falling speed; quasi-linear: the linear critical "
                    "speed with the nonlinearities' equivalents at each amplitude; all: the four")
    bf.add_argument("--coordinate", help="the amplitude's coordinate (default: the first wheelset's y)")
    bf.add_argument("--max-amplitude", default="20 mm", metavar="LENGTH",
                    help="the continuation stops beyond this peak (default 20 mm)")
    bf.add_argument("--step", default="1 m/s", metavar="SPEED", help="brute force: the speed step (default 1 m/s)")
    bf.add_argument("--disturbance", default="6 mm", metavar="LENGTH",
                    help="brute force and ramp: the coordinate's initial displacement (default 6 mm)")
    bf.add_argument("--ramp-rate", default="0.5 m/s^2", metavar="ACCELERATION",
                    help="ramp: the deceleration (default 0.5 m/s^2; slower is nearer the attractors)")
    bf.add_argument("--workers", type=int, default=1, metavar="N", help="processes sharing the continuation's "
                    "flows (default 1; the results do not depend on it)")
    bf.add_argument("--plot", metavar="FILE", help="the bifurcation diagram (PNG, PDF or SVG)")


def _cmd_bifurcation(args) -> int:
    import numpy as np

    from .analysis.bifurcation import bifurcation
    from .report.progress import ProgressBar
    from .report.tables import bifurcation_table, to_json
    from .units import to_si

    _check_plot_path(args.plot)
    model = _load(args)
    vmin, vmax = _range(args.range)
    try:
        max_amplitude = to_si(args.max_amplitude, "length")
        step = to_si(args.step, "speed")
        disturbance = to_si(args.disturbance, "length")
        rate = to_si(args.ramp_rate, "acceleration")
    except ModelError as exc:
        raise RequestError(f"--max-amplitude/--step/--disturbance/--ramp-rate: {exc.message}") from None
    for name, value in (("--max-amplitude", max_amplitude), ("--step", step), ("--disturbance", disturbance),
                        ("--ramp-rate", rate)):
        if not (np.isfinite(value) and value > 0):
            raise RequestError(f"{name}: expected a positive value, got {value:g}")
    cores = os.cpu_count() or 1
    if not 1 <= args.workers <= 4 * cores:
        raise RequestError(f"--workers: expected 1 to {4 * cores} (this machine has {cores} cores), got {args.workers}")
    if disturbance > 0.05:
        raise RequestError(f"--disturbance {disturbance:g} m is beyond a disturbance the model describes (at most "
                           "50 mm)")
    bar = ProgressBar("bifurcation")
    count = [0]
    methods = ("continuation", "brute-force", "ramp", "quasi-linear") if args.method == "all" else (args.method,)
    total = (120 if "continuation" in methods else 0) + \
        (int((vmax - vmin) / step) + 1 if "brute-force" in methods else 0) + (1 if "ramp" in methods else 0) + \
        (1 if "quasi-linear" in methods else 0)

    def tick(_):           # orbits and runs (the continuation stops early when the branch leaves the range)
        count[0] += 1
        bar(min(count[0], total), total)

    try:
        res = bifurcation(model, vmin, vmax, method=args.method, coordinate=args.coordinate,
                          max_amplitude=max_amplitude, brute_step=step, disturbance=disturbance, ramp_rate=rate,
                          on_point=tick, workers=args.workers)
    finally:
        bar.close()
    print(to_json(res.to_dict()) if args.format == "json" else bifurcation_table(res))
    if args.plot:
        _agg()
        _save(res.plot(), args.plot)
    return EXIT_OK


def _add_report(sub) -> None:
    rp = sub.add_parser("report", help="an engineer's report in one self-contained HTML file",
                        description="One HTML file (no network needed to view it): the model, the eigenvalues "
                                    "and mode shapes at the operating speed (with an animated top view of each "
                                    "mode), the critical speeds, the root locus and damping against speed, and "
                                    "on request a damping criterion, the stiff limit and the nonlinear critical "
                                    "speed.")
    _common(rp, formats=("html", "json", "pdf"))
    rp.add_argument("--speed", help="the eigenvalue table's speed, m/s or with units (default the model's)")
    rp.add_argument("--range", dest="speed_range", default=DEFAULT_RANGE, metavar="VMIN:VMAX",
                    help=f"the speed range of the critical speed and the plots (default {DEFAULT_RANGE})")
    rp.add_argument("--min-damping", metavar="RATIO", help="a damping criterion (5%% or 0.05): the speed below "
                    "which every mode keeps it, drawn on the damping plot")
    rp.add_argument("--limit", action="store_true", help="add the stiff-limit table (railstab limit)")
    rp.add_argument("--nonlinear", choices=("continuation", "brute-force", "ramp", "quasi-linear"),
                    help="add the nonlinear critical speed by this method (railstab bifurcation; can take minutes)")
    rp.add_argument("--output", "-o", metavar="FILE",
                    help="the HTML file (default report.html), or with --format pdf the PDF (default report.pdf, "
                    "printed by a headless Chromium); --format json prints the numbers instead")


def _cmd_report(args) -> int:
    from .report.html import build_report
    from .report.progress import ProgressBar
    from .report.tables import to_json

    model = _load(args)
    lo, hi = _range(args.speed_range)
    steps = 3 + (args.min_damping is not None) + bool(args.limit) + (args.nonlinear is not None)
    bar = ProgressBar("report")
    done = [0]

    def tick(step):
        done[0] += 1
        bar(done[0], steps)

    pdf = args.format == "pdf"
    given_output = args.output is not None
    if args.output is None:
        args.output = "report.pdf" if pdf else "report.html"
    if pdf and not args.output.lower().endswith(".pdf"):
        raise RequestError(f"--output: expected a .pdf file with --format pdf, got {args.output!r}")
    if args.format not in ("json", "pdf") and not args.output.lower().endswith((".html", ".htm")):
        raise RequestError(f"--output: expected an .html file, got {args.output!r}")
    if args.format == "json" and given_output:
        raise RequestError("--output is for the page (--format html or pdf): --format json prints the numbers")
    if args.format != "json":
        folder = os.path.dirname(os.path.abspath(args.output))
        if not os.path.isdir(folder) or not os.access(folder, os.W_OK):
            raise RequestError(f"--output: cannot write {args.output!r} (no such folder, or not writable)")
    if args.min_damping is not None:
        from .analysis.damping import parse_damping

        parse_damping(args.min_damping)
    try:
        rep = build_report(model, _speed(args.speed), lo, hi, min_damping=args.min_damping, limit=args.limit,
                           nonlinear=args.nonlinear, progress=tick)
    finally:
        bar.close()
    if args.format == "json":
        print(to_json(rep.to_dict()))
        return EXIT_OK
    try:
        rep.save_pdf(args.output) if pdf else rep.save(args.output)
    except OSError as exc:
        raise RequestError(f"--output: cannot write {args.output!r}: {exc}") from None
    print(f"wrote {args.output}: {rep.critical.summary()}")
    return EXIT_OK


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="railstab", description="Stability of railway vehicles by Lagrange equations of the "
                "first kind: eigenvalues, mode shapes, verdict.",
                epilog="Run 'railstab COMMAND --help' for a command's options.")
    p.add_argument("--version", action="version", version=f"railstab {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    _add_modes(sub)
    _add_critical_speed(sub)
    _add_simulate(sub)
    _add_bifurcation(sub)
    _add_report(sub)
    _add_sweep(sub)
    _add_compare(sub)
    _add_limit(sub)
    _add_study(sub)
    _add_sensitivity(sub)
    _add_check(sub)
    _add_models(sub)
    _add_conicity(sub)
    _add_contact(sub)
    return p





def _load(args):
    from .model import load_model, parse_override

    overrides = [parse_override(s) for s in args.overrides]
    name = args.model or DEFAULT_MODEL
    return load_model(name, variant=args.variant, overrides=overrides)


def _speed(text: str | None) -> float | None:
    from .units import parse_speed

    return None if text is None else parse_speed(text, "--speed")


def _range(text: str) -> tuple[float, float]:
    from .units import parse_range

    return parse_range(text, "--range")


def _check_plot_path(path: str | None) -> None:
    if path is None:
        return
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".png", ".svg", ".pdf"):
        raise RequestError(f"--plot: expected a .png, .svg or .pdf file, got {path!r}")
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise RequestError("--plot needs matplotlib: pip install matplotlib") from None


def _save(fig, path: str) -> None:
    import matplotlib.pyplot as plt

    try:
        fig.savefig(path, bbox_inches="tight", dpi=130)
    except OSError as exc:
        raise RequestError(f"--plot: cannot write {path!r}: {exc}") from None
    finally:
        plt.close(fig)
    print(f"wrote {path}", file=sys.stderr)


def _agg():
    import matplotlib

    matplotlib.use("Agg")


def _cmd_critical(args) -> int:
    from .analysis.critical import critical_speed
    from .report.tables import critical_table, to_json

    _check_plot_path(args.plot)
    lo, hi = _range(args.speed_range)
    model = _load(args)
    from .analysis.critical.solver import check_verify

    check_verify(args.verify, "--verify")
    from .units import parse_speed

    fail_below = parse_speed(args.fail_below, "--fail-below") if args.fail_below is not None else None
    if fail_below is not None and not args.fail_on_unstable:
        raise RequestError("--fail-below is for --fail-on-unstable (give both)")
    threshold = _damping_arg(args.min_damping)
    res = critical_speed(model, lo, hi, tol=args.tol, method=args.method, all_crossings=args.all,
                         verify=args.verify)
    damping = _damping_limit(model, lo, hi, threshold)
    if args.format == "json":
        doc = res.to_dict()
        if damping is not None:
            doc["damping_criterion"] = damping.to_dict()
        print(to_json(doc))
    else:
        print(critical_table(res) + ("" if damping is None else "\n" + damping.summary()))
    if args.plot:
        import numpy as np

        from .analysis.tracking import sweep

        _agg()
        _save(res.plot(sweep(model, np.linspace(lo, hi, 200), method=args.method)), args.plot)
    if args.fail_on_unstable:
        lost = res.status == "unstable-at-low-end" or res.critical is not None
        if lost and (fail_below is None or res.status == "unstable-at-low-end" or res.critical.speed < fail_below):
            what = ("unstable at the low end of the range" if res.status == "unstable-at-low-end" else
                    f"the critical speed {res.critical.speed:.6g} m/s ({res.critical.speed * 3.6:.6g} km/h) is in the "
                    "range" + ("" if fail_below is None else f", below {fail_below:.6g} m/s ({fail_below * 3.6:.6g} km/h)"))
            print(f"railstab: --fail-on-unstable: {what}: exit status {EXIT_UNSTABLE}", file=sys.stderr)
            return EXIT_UNSTABLE
    return EXIT_OK


def _damping_arg(text):
    """--min-damping as a ratio (None when not given)."""
    if text is None:
        return None
    from .analysis.damping import parse_damping

    return parse_damping(text)


def _damping_limit(model, lo, hi, threshold):
    if threshold is None:
        return None
    from .analysis.damping import damping_limit

    return damping_limit(model, lo, hi, threshold)


def _cmd_sweep(args) -> int:
    import numpy as np

    from .report.tables import sweep_table, to_json
    from .report.progress import ProgressBar
    from .analysis.tracking import sweep

    _check_plot_path(args.plot)
    lo, hi = _range(args.speed_range)
    if not 2 <= args.steps <= 10_000_000:     # below that bound, the sweep's memory estimate decides
        raise RequestError(f"--steps: expected 2 to 10000000 speeds, got {args.steps}")
    threshold = _damping_arg(args.min_damping)
    model = _load(args)
    bar = ProgressBar("sweep")
    try:
        res = sweep(model, np.linspace(lo, hi, args.steps), method=args.method, progress=bar)
    finally:
        bar.close()
    damping = _damping_limit(model, lo, hi, threshold)
    if args.format == "json":
        doc = res.to_dict()
        if damping is not None:
            doc["damping_criterion"] = damping.to_dict()
        print(to_json(doc))
    elif args.format == "csv":
        sys.stdout.write(res.to_csv())
        if damping is not None:
            print(f"railstab: {damping.summary()}", file=sys.stderr)
    else:
        print(sweep_table(res) + ("" if damping is None else "\n" + damping.summary()))
    if args.plot:
        _agg()
        _save(res.plot(min_damping=damping), args.plot)
    return EXIT_OK


def _cmd_compare(args) -> int:
    from .analysis.variants import compare
    from .model import parse_override
    from .report.tables import compare_table, to_json

    _check_plot_path(args.plot)
    variants = _names(args.variants, "--variants")
    shapes = _numbers(args.shapes, "--shapes") if args.shapes is not None else None
    overrides = [parse_override(s) for s in args.overrides]
    res = compare(args.model or DEFAULT_MODEL, variants, speed=_speed(args.speed), method=args.method,
                  overrides=overrides)
    print(to_json(res.to_dict()) if args.format == "json" else compare_table(res, shapes))
    if args.plot:
        _agg()
        _save(res.plot(), args.plot)
    return EXIT_OK


def _cmd_limit(args) -> int:
    import numpy as np

    from .analysis.limit import stiff_limit
    from .report.tables import limit_table, to_json
    from .units import to_si

    _check_plot_path(args.plot)
    parts = args.stiffness.split(":")
    if len(parts) != 2:
        raise RequestError(f"--stiffness: expected KMIN:KMAX, got {args.stiffness!r}")
    dirs = _names(args.directions, "--directions")
    if args.mode is not None and not args.plot:
        raise RequestError("--mode chooses the mode of --plot; give --plot FILE too")
    dim = "angular_stiffness" if dirs == ["yaw"] else "stiffness"
    try:
        lo, hi = (to_si(p.strip(), dim) for p in parts)
    except ModelError as exc:
        raise RequestError(f"--stiffness: {exc.message}") from None
    if not 0 < lo < hi:
        raise RequestError(f"--stiffness: expected 0 < KMIN < KMAX, got {args.stiffness!r}")
    if not 2 <= args.steps <= 1000:
        raise RequestError(f"--steps: expected 2 to 1000, got {args.steps}")
    model = _load(args)
    res = stiff_limit(model, args.connections, dirs, np.geomspace(lo, hi, args.steps), speed=_speed(args.speed),
                      method=args.method)
    if args.mode is not None and not any(pr.index == args.mode for pr in res.pairs):
        raise RequestError(f"--mode {args.mode}: the constrained modes with an elastic counterpart are "
                           f"{', '.join(str(pr.index) for pr in res.pairs) or 'none'}")
    print(to_json(res.to_dict()) if args.format == "json" else limit_table(res))
    if args.plot:
        _agg()
        _save(res.plot(mode=args.mode), args.plot)
    return EXIT_OK


def _cmd_study(args) -> int:

    from .model import parse_override
    from .report.tables import study_table, to_json
    from .report.progress import ProgressBar
    from .study import grid_points, parse_sample, parse_vary, run_study, sample_points, sobol_analysis

    _check_plot_path(args.plot)
    lo, hi = _range(args.speed_range)
    if bool(args.vary) == bool(args.sample):
        raise RequestError("give either --vary (a grid) or --sample (random or quasi-random points)")
    if args.resume and not args.output:
        raise RequestError("--resume needs --output")
    if args.resume and args.overwrite:
        raise RequestError("--resume keeps the results in --output, --overwrite replaces them: give one")
    if args.chunk < 1:
        raise RequestError("--chunk must be at least 1")
    overrides = [parse_override(s) for s in args.overrides]
    source = args.model or DEFAULT_MODEL
    evaluator = None
    if args.quantity == "damping":
        from .model import load_model
        from .study import LeastDamping

        speed = _speed(args.speed)
        if speed is None:
            base = load_model(source, variant=args.variant, overrides=overrides)
            if base.speed is None:
                raise RequestError("--quantity damping needs --speed (the model gives none)")
            speed = base.speed
        evaluator = LeastDamping(speed)
    elif args.speed is not None:
        raise RequestError("--speed is for --quantity damping; the critical speed is searched in --range")
    if args.min_damping is not None:
        if args.quantity != "critical-speed":
            raise RequestError(f"--min-damping is its own quantity (the damping criterion's speed): not with "
                               f"--quantity {args.quantity}")
        from .study import DampingCriterion

        evaluator = DampingCriterion(lo, hi, _damping_arg(args.min_damping))
    nonlinear = (args.method, args.coordinate, args.max_amplitude)
    if args.quantity == "nonlinear-critical-speed":
        from .study import NonlinearCriticalSpeeds
        from .units import to_si

        evaluator = NonlinearCriticalSpeeds(lo, hi, method=args.method or "continuation", coordinate=args.coordinate,
                                            max_amplitude=to_si(args.max_amplitude or "20 mm", "length",
                                                                key="--max-amplitude"))
    elif any(x is not None for x in nonlinear):
        raise RequestError("--method, --coordinate and --max-amplitude are for --quantity nonlinear-critical-speed")
    bar = ProgressBar("study")
    common = dict(variant=args.variant, overrides=overrides, tol=args.tol, verify=args.verify, output=args.output,
                  resume=args.resume, overwrite=args.overwrite, evaluator=evaluator,
                  workers=args.workers, scheduler=args.scheduler, chunk=args.chunk, progress=bar)
    try:
        if args.vary:
            axes = [parse_vary(v) for v in args.vary]
            res = run_study(source, [a.name for a in axes], grid_points(axes), lo, hi, axes=axes, **common)
        else:
            dists = [parse_sample(s) for s in args.sample]
            if args.indices:
                _, res = sobol_analysis(source, dists, args.samples, lo, hi, seed=args.seed, **common)
            else:
                pts = sample_points(dists, args.samples, args.design, args.seed)
                res = run_study(source, [d.name for d in dists], pts, lo, hi, distributions=dists, **common)
    finally:
        bar.close()
    if args.format == "json":
        print(to_json(res.to_dict(args.output)))
    else:
        print(study_table(res, args.output))
    if args.plot:
        _agg()
        _save(res.plot(), args.plot)
    return EXIT_OK


def _cmd_sensitivity(args) -> int:
    from .report.tables import sensitivity_table, to_json
    from .analysis.sensitivities import sensitivity

    _check_plot_path(args.plot)
    lo, hi = _range(args.speed_range)
    model = _load(args)
    params = _names(args.parameters, "--parameters") if args.parameters is not None else None
    res = sensitivity(model, lo, hi, parameters=params)
    print(to_json(res.to_dict()) if args.format == "json" else sensitivity_table(res))
    if args.plot:
        _agg()
        _save(res.plot(), args.plot)
    return EXIT_OK


def _indices(text: str, result) -> list[int]:
    if text == "least":
        worst = result.least_stable
        return [worst.index] if worst else []
    if text == "all":
        return [m.index for m in result.physical]
    out = []
    for j in _numbers(text, "--shapes"):
        if not 1 <= j <= len(result.modes):
            raise RequestError(f"--shapes: there is no mode {j} (modes are numbered 1 to {len(result.modes)})")
        out.append(j)
    return out


def _cmd_modes(args) -> int:
    from .analysis.modal import modes
    from .report.tables import modes_csv, modes_table, shapes_table, to_json

    _check_plot_path(args.plot)
    model = _load(args)
    result = modes(model, speed=_speed(args.speed), method=args.method)
    shapes = _indices(args.shapes, result) if args.shapes is not None else None
    if args.format == "json":
        print(to_json(result.to_dict()))
    elif args.format == "csv":
        sys.stdout.write(modes_csv(result))
    else:
        print(modes_table(result, show_all=args.all))
        if shapes:
            print()
            print(shapes_table(result, shapes))
    if args.plot:
        _plot(result, args.plot)
    if args.fail_on_unstable and result.verdict == "unstable":
        print(f"railstab: --fail-on-unstable: unstable at {result.speed:.6g} m/s: exit status {EXIT_UNSTABLE}",
              file=sys.stderr)
        return EXIT_UNSTABLE
    return EXIT_OK


def _plot(result, path: str) -> None:
    _agg()
    _save(result.plot(), path)


def _cmd_check(args) -> int:
    from .mechanics.assembly import assemble
    from .linear.formulation import formulate
    from .report.tables import check_csv, check_report, check_table, to_json

    speed = _speed(args.speed)
    model = _load(args)
    report = check_report(model, formulate(assemble(model), args.method))
    if speed is not None:
        report["speed"] = speed
    # every variant of the file must load too
    problems = {}
    for name in model.variants:
        if name == model.variant:
            continue
        try:
            formulate(assemble(model.with_overrides(variant=name)), args.method)
        except RailstabError as exc:
            problems[name] = str(exc)
    report["variant_errors"] = problems
    if args.format == "json":
        print(to_json(report))
    elif args.format == "csv":
        sys.stdout.write(check_csv(report))
    else:
        print(check_table(report))
    if problems:
        for name, msg in problems.items():
            print(f"railstab: error: variant {name}: {msg}", file=sys.stderr)
        return EXIT_USAGE
    return EXIT_OK


def _amplitudes(text: str) -> list[float]:
    """``--amplitudes``: '1,2,3 mm' (one unit at the end for all), '1 mm,2 mm', or bare numbers (m)."""
    from .units import parse_request_value

    parts = _names(text, "--amplitudes")
    read = [parse_request_value(p, "--amplitudes", None) for p in parts]
    with_unit = [dims is not None for _, dims in read]
    if with_unit[-1] and not any(with_unit[:-1]) and len(parts) > 1:      # '1,2,3 mm'
        unit = parts[-1].split(None, 1)[1] if " " in parts[-1].strip() else None
        if unit is None:
            raise RequestError(f"--amplitudes: write the unit after a space, e.g. '1,2,3 mm', got {text!r}")
        parts = [f"{p} {unit}" for p in parts[:-1]] + [parts[-1]]
    elif any(with_unit) and not all(with_unit):
        raise RequestError(f"--amplitudes: give the unit once at the end ('1,2,3 mm') or with every amplitude, "
                           f"got {text!r}")
    from .units import to_si

    out = []
    for p in parts:
        try:
            out.append(to_si(p, "length"))
        except ModelError as exc:
            raise RequestError(f"--amplitudes: {exc.message}") from None
    return out


def _inclination(text: str) -> float:
    from .mechanics.contact.profiles import parse_inclination

    try:
        return parse_inclination(text)
    except RequestError as exc:
        raise RequestError(f"--{exc}") from None


def _length(text: str, name: str) -> float:
    from .units import to_si

    try:
        v = to_si(text, "length")
    except ModelError as exc:
        raise RequestError(f"{name}: {exc.message}") from None
    if not v > 0:
        raise RequestError(f"{name}: expected a positive length, got {text!r}")
    return v


def _geometry(args, y=None, rolling_radius=0.46):
    from .mechanics.contact.geometry import contact_geometry
    from .mechanics.contact.profiles import rail_profile, wheel_profile

    if not args.wheel or not args.rail:
        raise RequestError("give both --wheel and --rail (e.g. --wheel S1002 --rail 60E1)")
    return contact_geometry(wheel_profile(args.wheel), rail_profile(args.rail), y=y,
                            gauge=_length(args.gauge, "--gauge"), back_to_back=_length(args.back_to_back, "--back-to-back"),
                            rolling_radius=rolling_radius, inclination=_inclination(args.inclination))


def _cmd_contact(args) -> int:
    import numpy as np

    from .report.tables import contact_table, to_json

    _check_plot_path(args.plot)
    shift, step = _length(args.shift, "--shift"), _length(args.step, "--step")
    n = int(round(shift / step))
    if n < 1 or n > 100_000:
        raise RequestError(f"--shift/--step: expected 1 to 100000 steps each way, got {n}")
    y = np.round(np.arange(-n, n + 1) * step, 12)
    geo = _geometry(args, y, _length(args.rolling_radius, "--rolling-radius"))
    patches = None
    if args.normal_load is not None:
        from .mechanics.contact.profiles import rail_profile, wheel_profile
        from .units import to_si

        try:
            load = to_si(args.normal_load, "force")
        except ModelError as exc:
            raise RequestError(f"--normal-load: {exc.message}") from None
        if not load > 0:
            raise RequestError(f"--normal-load: expected a positive force, got {args.normal_load!r}")
        patches = geo.contact_patches(wheel_profile(args.wheel), rail_profile(args.rail), load)
    if args.format == "json":
        doc = geo.to_dict()
        if patches is not None:
            doc["patches"] = {k: v.tolist() for k, v in patches.items()}
        print(to_json(doc))
    elif args.format == "csv":
        sys.stdout.write(geo.to_csv(patches))
    else:
        print(contact_table(geo, patches=patches))
    if args.plot:
        from .mechanics.contact.profiles import rail_profile, wheel_profile

        _agg()
        _save(geo.plot(wheel=wheel_profile(args.wheel), rail=rail_profile(args.rail)), args.plot)
    return EXIT_OK


def _cmd_conicity(args) -> int:
    import numpy as np

    from .mechanics.contact.conicity import DEFAULT_AMPLITUDES, METHODS, RollingRadiusDifference, equivalent_conicity
    from .report.tables import conicity_table, to_json
    from .units import to_si

    _check_plot_path(args.plot)
    lengths = {}
    for name, text in (("--contact-distance", args.contact_distance), ("--rolling-radius", args.rolling_radius)):
        try:
            lengths[name] = to_si(text, "length")
        except ModelError as exc:
            raise RequestError(f"{name}: {exc.message}") from None
    if (args.delta_r is None) == (args.wheel is None and args.rail is None):
        raise RequestError("give either --delta-r FILE.csv or --wheel and --rail")
    if args.delta_r is not None:
        table = RollingRadiusDifference.from_csv(args.delta_r)
    else:
        table = _geometry(args, rolling_radius=lengths["--rolling-radius"]).rolling_radius_difference()
    if args.amplitudes is None:     # the default amplitudes the table covers (said in the output)
        reach = table.reach(args.method)
        amps = [a for a in DEFAULT_AMPLITUDES if a <= reach]
        if not amps:
            raise RequestError(f"--delta-r {args.delta_r}: the table covers amplitudes up to {reach * 1e3:.3g} mm "
                               f"only; give --amplitudes")
    else:
        amps = _amplitudes(args.amplitudes)
    kw = dict(contact_distance=lengths["--contact-distance"], rolling_radius=lengths["--rolling-radius"])
    res = equivalent_conicity(table, np.array(amps), args.method, **kw)
    if args.format == "json":
        print(to_json(res.to_dict()))
    elif args.format == "csv":
        sys.stdout.write(res.to_csv())
    else:
        at3 = {}
        for m in METHODS:
            if table.reach(m) >= 3e-3:
                at3[m] = equivalent_conicity(table, [3e-3], m, **kw).equivalent_conicity[0]
        print(conicity_table(res, at3, defaulted=args.amplitudes is None))
    if args.plot:
        _agg()
        _save(res.plot(), args.plot)
    return EXIT_OK


def _initial_values(items, coordinates) -> dict:
    """``--initial COORD=VALUE`` pairs: a displacement (m, rad) or, with a prime, a rate (m/s, rad/s)."""
    from .model.checks import suggest
    from .units import to_si

    out = {}
    for item in items:
        if "=" not in item:
            raise RequestError(f"--initial: expected COORD=VALUE ('ws1.y=5 mm'), got {item!r}")
        key, value = (part.strip() for part in item.split("=", 1))
        rate = key.endswith("'")
        name = key[:-1] if rate else key
        if name not in coordinates:
            raise RequestError(f"--initial: unknown coordinate {name!r}{suggest(name, coordinates)}")
        angle = name.rsplit(".", 1)[1] in ("roll", "pitch", "yaw", "spin")
        dimension = ("rate" if rate else "dimensionless") if angle else ("speed" if rate else "length")
        if rate and angle and any(u in value for u in ("Hz", "rpm", "/min")):
            raise RequestError(f"--initial {item!r}: give an angular rate in rad/s (a frequency in Hz is not one)")
        try:
            v = to_si(value, dimension)
        except ModelError as exc:
            raise RequestError(f"--initial {item!r}: {exc.message}") from None
        if key in out:
            raise RequestError(f"--initial: {key} is given twice")
        out[key] = float(v)
    return out


def _ramp_ends(text: str) -> tuple[float, float]:
    """``V1:V2`` of ``--ramp``: two speeds (either order), each with units or in m/s."""
    if text.count(":") != 1:
        raise RequestError(f"--ramp: expected V1:V2 ('200 km/h:300 km/h'), got {text!r}")
    a, b = text.split(":")
    return _ramp_speed(a), _ramp_speed(b)


def _ramp_speed(text: str) -> float:
    from .units import parse_speed

    return parse_speed(text.strip(), "--ramp")


def _cmd_simulate(args) -> int:
    import numpy as np

    from .analysis.simulation import simulate
    from .analysis.simulation.run import distance_run
    from .report.progress import ProgressBar
    from .report.tables import simulation_table, to_json
    from .units import to_si

    _check_plot_path(args.plot)
    model = _load(args)
    if args.ramp is not None and args.speed is not None:
        raise RequestError("give --speed or --ramp, not both")
    if args.ramp is not None:
        speed = _ramp_ends(args.ramp)
    else:
        speed = _speed(args.speed) if args.speed is not None else model.speed
    if speed is None:
        raise RequestError("--speed: the model has no default speed; give one ('250 km/h')")
    try:
        duration = to_si(args.duration, "time")
        every = to_si(args.every, "time")
    except ModelError as exc:
        raise RequestError(f"--duration/--every: {exc.message}") from None
    initial = _initial_values(args.initial, model.coordinates)
    if args.output and not args.output.endswith((".csv", ".parquet")):
        raise RequestError(f"--output: expected a .csv or .parquet file, got {args.output!r}")
    if args.output:
        folder = os.path.dirname(os.path.abspath(args.output))
        if not os.path.isdir(folder) or not os.access(folder, os.W_OK):
            raise RequestError(f"--output {args.output}: the folder {folder} does not exist or cannot be written")
    criterion, frame_criterion = None, None
    limits = args.sum_y_limit is not None or args.frame_acceleration_limit is not None
    if limits != (args.window is not None):
        raise RequestError("--window goes with --sum-y-limit or --frame-acceleration-limit (the criteria's limit and "
                           "window)")
    if (args.frame_acceleration_limit is None) != (args.frame is None):
        raise RequestError("--frame-acceleration-limit and --frame go together (the limit and the coordinate, "
                           "'frame.y')")
    try:
        window = to_si(args.window, "length") if args.window is not None else None
        if args.sum_y_limit is not None:
            criterion = (to_si(args.sum_y_limit, "force"), window)
        if args.frame_acceleration_limit is not None:
            frame_criterion = (to_si(args.frame_acceleration_limit, "acceleration"), window)
    except ModelError as exc:
        raise RequestError(f"--sum-y-limit/--frame-acceleration-limit/--window: {exc.message}") from None
    for crit in (criterion, frame_criterion):
        if crit is not None and not (crit[0] > 0 and crit[1] > 0):
            raise RequestError("--sum-y-limit, --frame-acceleration-limit and --window must be positive")
    if args.frame is not None and args.frame not in model.coordinates:
        from .model.checks import suggest

        raise RequestError(f"--frame: unknown coordinate {args.frame!r}{suggest(args.frame, model.coordinates)}")
    if args.frame is not None and args.frame.rsplit(".", 1)[1] not in ("x", "y", "z"):
        raise RequestError(f"--frame {args.frame}: expected a lateral (or longitudinal, vertical) displacement such as "
                           "'frame.y': the limit is an acceleration in m/s^2, not an angular one")
    if window is not None:
        ends = speed if isinstance(speed, (tuple, list)) else (speed, speed)
        needed = window / (0.5 * (ends[0] + ends[1]))
        if needed > duration:
            raise RequestError(f"--window {window:g} m takes {needed:.3g} s at the run's mean speed, longer than the "
                               f"--duration {duration:g} s")
    if args.forces and not args.output:
        raise RequestError("--forces adds columns to --output: give --output FILE.csv")
    if args.forces and args.linear:
        raise RequestError("--forces with --linear: the wheel-rail forces are the element laws', not the linear "
                           "equations'; give one of them")
    if args.output and args.output.endswith(".parquet"):
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise RequestError("--output .parquet needs pyarrow (pip install 'railstab[parquet]')") from None
    track = None
    if args.track_alignment is not None:
        from .analysis.simulation.track import read_alignment

        track = read_alignment(args.track_alignment)
    bar = ProgressBar("simulate")
    count = int(np.floor(duration / every + 1e-9)) + 1 if every > 0 else 0
    wheelsets = [w.name for w in model.wheelsets if "y" in w.dofs] if args.forces else []
    dae_box = {}
    files = {}
    try:
        def on_output(i, t, q, v, lam, v_now):
            out = files.get("csv")
            if out is None and args.output and args.output.endswith(".csv"):
                # opened at the first output, once the run's input is checked (a refused run leaves an
                # existing file as it was)
                out = files["csv"] = open(args.output, "w", newline="", encoding="utf-8")
                out.write(",".join(["t"] + list(model.coordinates) + [f"{w}.Y" for w in wheelsets]) + "\n")
            if out is not None:
                extra = []
                if wheelsets:
                    forces = dae_box["dae"].guiding_forces(q, v, lam, v_now, distance_run(speed, duration, t))
                    extra = [repr(forces[w]) for w in wheelsets]
                out.write(",".join([repr(float(t))] + [repr(float(x)) for x in q] + extra) + "\n")
                if i % 100 == 0:
                    out.flush()
            bar(i + 1, count)

        from .analysis.simulation.system import VehicleDAE

        dae_box["dae"] = VehicleDAE(model, linear=args.linear) if wheelsets else None
        if wheelsets and track is not None:
            dae_box["dae"].set_track(track)
        res = simulate(model, speed, duration, initial=initial, every=every, solver=args.solver, rtol=args.rtol,
                       atol=args.atol, linear=args.linear, jacobian=args.jacobian, on_output=on_output, track=track)
    finally:
        bar.close()
        if files.get("csv") is not None:
            files["csv"].close()
    if args.output and args.output.endswith(".parquet"):
        import pyarrow as pa
        import pyarrow.parquet as pq

        columns = {"t": res.t, **{c: res.q[:, k] for k, c in enumerate(res.coordinates)}}
        if wheelsets:
            columns.update({f"{w}.Y": f for w, f in res.guiding_forces().items() if w in wheelsets})
        table = pa.table(columns)
        pq.write_table(table, args.output)
    summary = res.to_dict()
    summary["output"] = args.output
    if criterion is not None:
        try:
            summary["instability"] = res.instability(*criterion)
        except ValueError as exc:
            raise RequestError(f"--sum-y-limit: {exc}") from None
    if frame_criterion is not None:
        try:
            summary["frame_acceleration"] = res.frame_acceleration(args.frame, *frame_criterion)
        except ValueError as exc:
            raise RequestError(f"--frame-acceleration-limit: {exc}") from None
    print(to_json(summary) if args.format == "json" else simulation_table(res, summary))
    if args.plot:
        _agg()
        _save(res.plot(), args.plot)
    return EXIT_OK


def _cmd_models(args) -> int:
    from .model import bundled_models
    from .report.tables import models_table, to_json

    info = bundled_models()
    print(to_json(info) if args.format == "json" else models_table(info))
    return EXIT_OK


def _cmd_none(parser) -> int:
    from .analysis.modal import modes

    parser.print_help()
    print()
    print(modes(DEFAULT_MODEL).summary())
    return EXIT_OK


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that a study stops its workers and releases its output."""


def _terminate_as_interrupt():
    """SIGTERM raises :class:`Terminated` in the main thread (the previous handler, to restore)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, frame):
        raise Terminated()

    return signal.signal(signal.SIGTERM, handler)


class _StdoutClosed(OSError):
    """Standard output cannot take the results: closed before the command started
    (``railstab ... >&-``), or its file is full."""


def _silence_stdout() -> None:
    """Point standard output at the null device, so the interpreter's last flush cannot fail again."""
    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.__stdout__.fileno() if sys.__stdout__ is not None else 1)
        os.close(fd)
    except (OSError, ValueError):   # pragma: no cover - nothing more to do
        pass


def _refuse_empty(args) -> None:
    """An option or argument given as an empty text is an error (never read as 'not given')."""
    for attr, name in (("model", "MODEL"), ("variant", "--variant"), ("output", "--output"), ("plot", "--plot"),
                       ("speed", "--speed"), ("scheduler", "--scheduler"), ("connections", "--connections"),
                       ("speed_range", "--range"), ("stiffness", "--stiffness"),
                       ("wheel", "--wheel"), ("rail", "--rail"), ("delta_r", "--delta-r")):
        value = getattr(args, attr, None)
        if isinstance(value, str) and not value.strip():
            raise RequestError(f"{name}: empty; give a value or leave the option out")
    for text in getattr(args, "overrides", None) or []:
        if not text.strip():
            raise RequestError("--set: empty; expected NAME=VALUE")


def _ignore_signals() -> None:
    """SIGINT and SIGTERM ignored from now on (the process is ending)."""
    import threading

    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``railstab`` console script; returns the exit status.

    With ``argv`` None (the process's own command line), an interrupt (Ctrl-C, SIGTERM) leaves
    further SIGINT and SIGTERM ignored while the process ends, so no sequence of them cuts the
    cleanup short; called with ``argv`` (tests, scripts), the handlers are restored.
    """
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)

    def show(message, category, filename, lineno, file=None, line=None):
        tag = "warning" if issubclass(category, RailstabWarning) else category.__name__
        print(f"railstab: {tag}: {message}", file=sys.stderr)

    warnings.showwarning = show
    restore = _plain_streams()
    previous_term = _terminate_as_interrupt()
    try:
        if args.command is None:
            return _cmd_none(parser)
        _refuse_empty(args)
        from .report.tables import set_speed_unit

        set_speed_unit(getattr(args, "units", None))
        threads = getattr(args, "threads", None)
        with _threads(threads if threads is not None or args.command == "study" else 1):
            status = {"modes": _cmd_modes, "check": _cmd_check, "models": _cmd_models,
                      "critical-speed": _cmd_critical, "sweep": _cmd_sweep, "compare": _cmd_compare,
                      "limit": _cmd_limit, "study": _cmd_study, "sensitivity": _cmd_sensitivity,
                      "conicity": _cmd_conicity, "contact": _cmd_contact,
                      "simulate": _cmd_simulate, "bifurcation": _cmd_bifurcation,
                      "report": _cmd_report}[args.command](args)
        sys.stdout.flush()           # a full disk or a closed pipe shows here, not at the interpreter's exit
        return status
    except RailstabError as exc:
        return _fail(str(exc))
    except BrokenPipeError:  # e.g. piped into head
        _silence_stdout()
        return EXIT_OK
    except _StdoutClosed as exc:
        _silence_stdout()
        return _fail(f"cannot write the results to standard output ({exc.strerror or exc})")
    except KeyboardInterrupt as exc:      # Ctrl-C or SIGTERM: further ones must not cut the exit short
        if argv is None:                  # the process's own command line: it ends now
            _ignore_signals()
            previous_term = None
        terminated = isinstance(exc, Terminated)
        print(f"railstab: {'terminated' if terminated else 'interrupted'} (what was written is kept)", file=sys.stderr)
        return 143 if terminated else 130
    except Exception as exc:  # noqa: BLE001 - last resort: exit 1, traceback on request
        if os.environ.get("RAILSTAB_DEBUG"):
            raise
        print(f"railstab: internal error: {type(exc).__name__}: {exc} "
              "(set RAILSTAB_DEBUG=1 for a traceback; please report it)", file=sys.stderr)
        return EXIT_INTERNAL
    finally:
        for name, stream in restore.items():
            setattr(sys, name, stream)
        if previous_term is not None:
            signal.signal(signal.SIGTERM, previous_term)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
