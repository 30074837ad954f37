"""Which code made a result: :func:`code_version`, the second half of a results-store key.

A stored run is reused only by code that computes the same thing. Two things decide it:

* :data:`RESULTS_VERSION`, bumped by hand with any change meant to alter what a run
  computes (Gymnasium's ``-vN`` rule), and regenerated golden files
  (``tests/uhs_lab/golden/``) pinning the new behaviour;
* the *code* of :data:`RESULT_SOURCES`, hashed from its syntax tree with docstrings
  removed — comments, docstrings and formatting never make a stored run stale, while an
  unannounced change of code does (the golden-trace tests then say whether it changed a
  result).

Every code whose results are known is registered in :data:`PUBLISHED` (a test fails until
it is): a refactor verified by the golden-trace tests maps its digest to the name its
stored runs carry (for the code before this scheme, a hash of the source bytes); a change
of results bumps :data:`RESULTS_VERSION` and registers the new digest under itself.
"""

from __future__ import annotations

import ast
import functools
import hashlib
from pathlib import Path

#: bump when a change alters what a run computes (and regenerate the golden files)
RESULTS_VERSION = 3

#: source whose change can change results: relative to the project root (folders
#: recursively)
RESULT_SOURCES = ("uhs_gym", "filters", "uhs_lab/episode.py", "uhs_lab/slam_env.py",
                  "uhs_lab/experiments/runner.py", "uhs_lab/experiments/spec.py")

#: files under :data:`RESULT_SOURCES` that no run reads (file formats, drawing, the command
#: line's error discipline, the dataset converter, the batched vector envs for RL): their
#: changes never stale a result
RESULT_EXCLUDE = ("uhs_gym/commandline.py", "uhs_gym/dataset_convert.py",
                  "uhs_gym/detection.py", "uhs_gym/mapfile.py", "uhs_gym/rendering.py",
                  "uhs_gym/tum.py", "uhs_gym/envs/batched_worlds.py",
                  "uhs_gym/envs/carlike_slam_vector.py", "filters/batched_ekf.py",
                  "filters/vector_belief.py")

#: digest (see :func:`source_digest`) -> the code version its stored runs are named by:
#: code whose runs were stored under a name of the earlier byte-hash scheme, verified
#: against them by the golden-trace tests
PUBLISHED: dict[str, str] = {
    # the typed study layer (#42): spec keys and all 147 golden runs unchanged
    "e8aefcb67e8a": "fd7b8321d01c",
    # hardening (#46): checks of input and files only; all 147 golden runs unchanged
    "18bb4a4bd240": "fd7b8321d01c",
    # the compiled particle kernels (#44): all 147 golden runs within 1e-9; whole
    # corridor runs (59,505 steps, seed 0) of FastSLAM 1.0 (1000) and 2.0 (100) with
    # unknown association give the stored runs' figures to 12 digits or more
    "121c8137ad3b": "fd7b8321d01c",
    # the kernels' shared landmark-term helpers (#44): all 148 golden runs within 1e-9
    "1a0f583357d9": "fd7b8321d01c",
    # hybrid fusion (#43), RESULTS_VERSION 2: known-id pairs over the fusion gate are
    # fused (gate_failure="fuse") and the constraints linearised where they hold
    # (linearisation="consistent"); the hybrids' 54 of the 148 golden runs changed,
    # regenerated
    "07fc0ecca180": "07fc0ecca180",
    # FastSLAM's belief and export, the scenarios' route geometry and the soak benchmark in
    # their own modules, --env-kwargs parsed by one
    # helper: all 148 golden runs unchanged
    "f9637a19727f": "07fc0ecca180",
    # the batched vector envs registered as vector_entry_point and the accurately-mapped
    # count added to map_metrics (a new key; every other value the same): all 149
    # golden runs unchanged
    "7dbd78e8aa89": "07fc0ecca180",
    # the scan's detection and clutter draws in one function the batched env shares:
    # all 149 golden runs unchanged
    "d0ba9b0767a5": "07fc0ecca180",
    # the thesis' selection rule as a loop-closure option of the hybrids
    # (loop_closure="select", default "join"), the stacking and pairing shared by both:
    # all 149 golden runs unchanged
    "65d1049de0d0": "07fc0ecca180",
    # FastSLAM 2.0's proposal drawn through a pivoted Cholesky factor (filters/pose_draw.py)
    # instead of an eigendecomposition, continuous in the covariance so the compiled and
    # numpy paths draw the same poses, RESULTS_VERSION 3: the FastSLAM 2.0 and UHS runs
    # (54 of the 149 golden runs) changed, regenerated; every other run unchanged
    "39fa72d106cf": "39fa72d106cf",
    # the compiled tree store (own_slots, in-place collection) and the kernels'
    # innovation planes (#44): all 149 golden runs unchanged
    "39b732b3de23": "39fa72d106cf",
    # the compiled ML association's range ring (a slot's largest trace bounds S_rr), an
    # exact pruning (#44): all 149 golden runs unchanged
    "ef3735008d50": "39fa72d106cf",
    # the kernels' angle wrap exported (filters.kernels.wrap), no other change
    "0671a8eee6b1": "39fa72d106cf",
    # SlotBounds in its own module (filters/slot_bounds.py): all 149 golden runs unchanged
    "c02d4312364f": "39fa72d106cf",
    # the compiled tree takes an empty scan (own_slots of no slot): golden runs unchanged
    "9f58ef89bcd2": "39fa72d106cf",
}


def _canonical(node: object) -> str:
    """A node's class and non-empty fields, recursively. Fields a newer Python adds
    (empty lists, ``None``) are left out, so the text does not depend on the version that
    parsed it; line numbers are attributes, not fields, and are never included."""
    if isinstance(node, ast.AST):
        fields = []
        for name in node._fields:
            value = getattr(node, name, None)
            if value is None or value == []:
                continue
            fields.append(f"{name}={_canonical(value)}")
        return f"{type(node).__name__}({','.join(fields)})"
    if isinstance(node, list):
        return "[" + ",".join(_canonical(v) for v in node) + "]"
    return repr(node)


def _strip_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if (body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                    and isinstance(body[0].value.value, str)):
                node.body = body[1:] or [ast.Pass()]
    return tree


def code_text(source: str) -> str:
    """The part of a module's ``source`` that can change what it computes: its syntax tree
    without docstrings, as canonical text (comments and formatting are not in the tree)."""
    return _canonical(_strip_docstrings(ast.parse(source)))


def _root() -> Path:
    return Path(__file__).resolve().parents[2]


def source_files(root: Path | None = None) -> list[Path]:
    """The ``.py`` files of :data:`RESULT_SOURCES` but :data:`RESULT_EXCLUDE`, in a fixed
    order."""
    root = root or _root()
    files: list[Path] = []
    for rel in RESULT_SOURCES:
        p = root / rel
        files.extend(sorted(p.rglob("*.py")) if p.is_dir() else [p])
    return [f for f in files if f.relative_to(root).as_posix() not in RESULT_EXCLUDE]


def source_digest(root: Path | None = None) -> str:
    """Hash (12 hex digits) of :data:`RESULTS_VERSION` and of the code (:func:`code_text`)
    of every file of :data:`RESULT_SOURCES`, with its path."""
    root = root or _root()
    h = hashlib.sha256(f"results-version {RESULTS_VERSION}".encode())
    for f in source_files(root):
        h.update(f.relative_to(root).as_posix().encode())
        h.update(b"\0")
        h.update(code_text(f.read_text(encoding="utf-8")).encode())
        h.update(b"\0")
    return h.hexdigest()[:12]


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """The version results of this code are stored under: :func:`source_digest`, or the
    earlier name of the same code (:data:`PUBLISHED`)."""
    digest = source_digest()
    return PUBLISHED.get(digest, digest)
