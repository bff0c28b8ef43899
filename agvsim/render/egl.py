"""Headless OpenGL for MuJoCo: EGL, which works without a display, on GPUs and on CPUs (Mesa).

MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when ``mujoco`` is first imported, so the
variable must be set before that import: :func:`ensure_egl` sets ``MUJOCO_GL=egl`` when it is
unset and refuses a conflicting choice. On CPU-only machines EGL runs on Mesa's llvmpipe,
which needs the Debian packages in :data:`EGL_PACKAGES`; OSMesa is not supported (it is not
installed on these machines and is several times slower than llvmpipe through EGL).

Should ``mujoco`` already have been imported without ``MUJOCO_GL`` (its default backend is
GLFW, which needs a display), :func:`egl_context_class` still gets EGL by importing
``mujoco.egl`` directly, so ``import agvsim.physics`` before the renderer is harmless.
Before the first context it imports ``triton`` when installed: Mesa's LLVM loaded before
triton's crashes the process once torch imports triton (see :func:`_load_bundled_llvm_first`).
:func:`check_egl` creates a tiny offscreen context once and turns any failure into
:class:`RenderUnavailable`, whose message says exactly what to install.
"""

from __future__ import annotations

import functools
import os
import sys

EGL_PACKAGES = ("libegl1", "libegl-mesa0", "libgl1-mesa-dri")
"""Debian/Ubuntu packages that provide EGL on Mesa (llvmpipe on CPU-only machines)."""
INSTALL_HINT = f"apt-get install {' '.join(EGL_PACKAGES)}"
"""The command that installs them (as root, after ``apt-get update``)."""


class RenderUnavailable(RuntimeError):
    """Off-screen rendering through EGL does not work on this machine (the message says why
    and what to install)."""


def _unavailable(reason: str) -> RenderUnavailable:
    return RenderUnavailable(
        f"MuJoCo cannot render off-screen through EGL: {reason}\n"
        f"Install Mesa's EGL (it renders on the CPU when there is no GPU):\n"
        f"    {INSTALL_HINT}\n"
        "and leave MUJOCO_GL unset or set it to 'egl' before anything imports mujoco. "
        "OSMesa (MUJOCO_GL=osmesa) is not supported."
    )


def _backend_of_imported_mujoco() -> str | None:
    """``MUJOCO_GL`` as the imported ``mujoco`` read it (``""`` when it was unset), or None
    when ``mujoco`` has not been imported yet."""
    if "mujoco" not in sys.modules:
        return None
    module = sys.modules.get("mujoco.rendering.classic.gl_context") or sys.modules.get("mujoco.gl_context")
    if module is not None and hasattr(module, "_MUJOCO_GL"):
        return str(module._MUJOCO_GL)
    context = getattr(sys.modules["mujoco"], "GLContext", None)
    module_name = getattr(context, "__module__", "") or ""
    return "egl" if module_name.startswith("mujoco.egl") else ""


def ensure_egl() -> None:
    """Make MuJoCo render through EGL: set ``MUJOCO_GL=egl`` if it is unset.

    Call it before anything imports ``mujoco`` (``agvsim.cli`` does, for ``agvsim render``).

    Raises:
        RuntimeError: ``MUJOCO_GL`` or ``PYOPENGL_PLATFORM`` asks for another backend, or
            ``mujoco`` was already imported with another backend chosen explicitly.
    """
    wanted = os.environ.get("MUJOCO_GL", "").strip().lower()
    if wanted and wanted != "egl":
        raise RuntimeError(
            f"MUJOCO_GL={os.environ['MUJOCO_GL']!r}, but agvsim renders off-screen through EGL only: "
            "unset MUJOCO_GL or set MUJOCO_GL=egl (OSMesa is not supported)"
        )
    platform = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    if platform and platform != "egl":
        raise RuntimeError(
            f"PYOPENGL_PLATFORM={os.environ['PYOPENGL_PLATFORM']!r} conflicts with EGL rendering: "
            "unset it or set PYOPENGL_PLATFORM=egl"
        )
    imported = _backend_of_imported_mujoco()
    if imported not in (None, "", "egl"):
        raise RuntimeError(
            f"mujoco was already imported with MUJOCO_GL={imported!r}; agvsim renders through EGL: "
            "set MUJOCO_GL=egl before anything imports mujoco"
        )
    os.environ.setdefault("MUJOCO_GL", "egl")


def _load_bundled_llvm_first() -> None:
    """Import ``triton`` (if installed and not yet imported) before Mesa loads its LLVM.

    Mesa's llvmpipe links the system's ``libLLVM``; triton (installed with CUDA builds of
    torch, and imported by torch lazily, e.g. when an optimizer is created) bundles its own
    LLVM. Loaded in that order, the second copy crashes the process with a segmentation fault
    while triton's extension module initialises; loaded triton first, both work (checked with
    mujoco 4.0.1, Mesa 22.3.6 / LLVM 15, triton 3.9). The import costs about 0.1 s.
    """
    if "triton" in sys.modules:
        return
    import importlib.util

    try:
        if importlib.util.find_spec("triton") is None:
            return
        import triton  # noqa: F401
    except Exception:  # a broken triton is torch's problem, not rendering's
        pass


def egl_context_class():
    """MuJoCo's EGL ``GLContext`` class (whatever backend ``import mujoco`` picked by default).

    Raises:
        RuntimeError: as :func:`ensure_egl`.
        RenderUnavailable: the EGL bindings cannot be loaded.
    """
    ensure_egl()
    _load_bundled_llvm_first()
    try:
        from mujoco.egl import GLContext
    except Exception as err:  # ImportError, OSError (no libEGL), AttributeError (old PyOpenGL)
        raise _unavailable(f"{type(err).__name__}: {err}") from err
    return GLContext


@functools.cache
def check_egl() -> str:
    """Create a small offscreen EGL context with a MuJoCo render context in it, once per process.

    Returns:
        The OpenGL renderer string (``"llvmpipe (LLVM 15.0.6, 256 bits)"`` on CPUs).

    Raises:
        RenderUnavailable: EGL does not work here; the message names the packages to install.
    """
    context_cls = egl_context_class()
    try:
        import mujoco

        context = context_cls(16, 16)
    except Exception as err:
        raise _unavailable(f"{type(err).__name__}: {err}") from err
    try:
        context.make_current()
        model = mujoco.MjModel.from_xml_string(
            "<mujoco><visual><global offwidth='16' offheight='16'/></visual>"
            "<worldbody><geom size='1'/></worldbody></mujoco>"
        )
        mjr = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        try:
            from OpenGL import GL

            name = GL.glGetString(GL.GL_RENDERER)
            renderer = name.decode() if isinstance(name, bytes) else str(name or "unknown")
        except Exception:  # the name is informative only
            renderer = "unknown"
        mjr.free()
    except Exception as err:
        raise _unavailable(f"{type(err).__name__}: {err}") from err
    finally:
        context.free()
    return renderer


__all__ = [
    "EGL_PACKAGES",
    "INSTALL_HINT",
    "RenderUnavailable",
    "check_egl",
    "egl_context_class",
    "ensure_egl",
]
