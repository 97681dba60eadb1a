"""The viewer tests' shared fixture: an EGL OpenGL context."""

import pytest


@pytest.fixture(scope="module")
def gl():
    """An EGL context; the GL tests skip (with the reason) where none can be made."""
    pytest.importorskip("moderngl", reason="moderngl is not installed (pip install 'warp-paper[viewer]')")
    from warp_paper.errors import GLUnavailable
    from warp_paper.viewer.gpu import headless_context

    try:
        ctx = headless_context()
    except GLUnavailable as exc:
        pytest.skip(f"no EGL OpenGL 3.3 context on this machine: {exc}")
    yield ctx
    ctx.release()
