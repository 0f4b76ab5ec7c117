"""The model's file: one ``.npz`` per exercise (``write_model``/``read_model``), no pickle:
numeric arrays plus a ``metadata`` array holding UTF-8 JSON (format name, version, exercise,
labels, shapes). Reading checks all of it, each array's header before its data, and raises
``ModelError`` naming the file and the key at fault.
"""

from __future__ import annotations

import io
import json
import zipfile
import zlib
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from poppy_coach.analysis import segmentation
from poppy_coach.analysis.calibration import Calibration
from poppy_coach.analysis.classifier import ErrorClassifier
from poppy_coach.analysis.features import (FEATURE_JOINTS, POSE_DIM, pose_manifold,
                                           time_pose_manifold)
from poppy_coach.analysis.gmm import RiemannianGMM
from poppy_coach.analysis.scoring import LEVELS
from poppy_coach.errors import ModelError
from poppy_coach.fileio import atomic_write_bytes
from poppy_coach.skeleton.joints import Joint

if TYPE_CHECKING:
    from poppy_coach.analysis.model import ExerciseModel

MODEL_FORMAT = "poppy-coach-exercise-model"
# 6: the joints taken relative to their rest are the model's (a still arm's too); 5: the
# orientations' own covariance floor (GMM layout 2); 4: the trunk relative to its rest
# posture (``rest_posture``); 3: calibration folds by subject, motion agreement (another
# movement); 2: calibration over alignment pairs, open end.
MODEL_VERSION = 6
# A shipped model (models/*.npz) is ~4 MB, ~7 MB unpacked: a header promising far more
# than these limits is corrupt.
MAX_ARRAY_BYTES = 256 * 2**20
MAX_MODEL_BYTES = 512 * 2**20


def write_model(model: ExerciseModel, path: str | Path) -> None:
    """Write ``model`` atomically as one .npz (no pickle)."""
    arrays = {f"gmm_{k}": v for k, v in model.gmm.to_arrays().items()}
    arrays.update(ideal_times=model.ideal_times, ideal_means=model.ideal_means,
                  ideal_covariances=model.ideal_covariances,
                  calibration_pairs=model.calibration.loo_pairs,
                  calibration_loo=model.calibration.loo_scores,
                  calibration_train=model.calibration.train_scores,
                  position_calibration_pairs=model.position_calibration.loo_pairs,
                  position_calibration_loo=model.position_calibration.loo_scores,
                  position_calibration_train=model.position_calibration.train_scores,
                  calibration_allowance=model.calibration.allowance,
                  position_calibration_allowance=model.position_calibration.allowance)
    meta = {"format": MODEL_FORMAT, "version": MODEL_VERSION, "exercise": model.exercise,
            "levels": list(LEVELS), "pose_dim": POSE_DIM,
            "pass_score": model.calibration.pass_score,
            "position_pass_score": model.position_calibration.pass_score,
            "motion_threshold": model.motion_threshold, "window_seconds": model.window_seconds,
            "band": model.band, "rest_joints": [j.name for j in model.rest_joints],
            "segments": {s: [[g.start, g.end, g.kind] for g in segs]
                         for s, segs in model.segments.items()},
            "classifier": None, "training": model.meta}
    if model.classifier is not None:
        clf_arrays, clf_meta = model.classifier.to_arrays()
        arrays.update({f"clf_{k}": v for k, v in clf_arrays.items()})
        meta["classifier"] = clf_meta
    arrays["metadata"] = np.frombuffer(json.dumps(meta).encode("utf-8"), dtype=np.uint8)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    atomic_write_bytes(path, buffer.getvalue())


def read_model(path: str | Path, exercise: str | None = None) -> dict[str, Any]:
    """Read and check a model file: the fields of its ``ExerciseModel``, by name;
    ``exercise``, when given, must match its exercise."""
    source = str(path)
    arrays = _read_npz(path, source)
    if "metadata" not in arrays:
        raise ModelError(source, "not a poppy-coach model (no metadata)")
    try:
        meta = json.loads(arrays["metadata"].tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise ModelError(source, "metadata is not JSON", where="key 'metadata'") from None
    if not isinstance(meta, dict) or meta.get("format") != MODEL_FORMAT:
        raise ModelError(source, f"not a {MODEL_FORMAT} file", where="key 'metadata'")
    if meta.get("version") != MODEL_VERSION:
        older = isinstance(meta.get("version"), int) and meta["version"] < MODEL_VERSION
        raise ModelError(source, f"model version {meta.get('version')!r} not supported "
                                 f"(this program reads version {MODEL_VERSION}"
                                 + ("; the file was made by an earlier poppy-coach, "
                                    "whose scores do not carry over" if older else "")
                                 + "): learn it again from its recordings with "
                                   "`poppy-coach learn`", where="key 'metadata'")
    _check_metadata(meta, source)
    if exercise is not None and meta.get("exercise") != exercise:
        raise ModelError(source, f"model of exercise {meta.get('exercise')!r}, "
                                 f"not {exercise!r}", where="key 'metadata'")
    try:
        return _fields(arrays, meta, source)
    except ModelError:
        raise
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise ModelError(source, f"inconsistent model: {e!r}") from None


def _fields(arrays: dict[str, np.ndarray], meta: dict, source: str) -> dict[str, Any]:
    """The checked ``ExerciseModel`` fields of a file's arrays and metadata."""
    def get(key: str, shape: tuple) -> np.ndarray:
        if key not in arrays:
            raise ModelError(source, "missing array", where=f"key '{key}'")
        a = arrays[key]
        if not np.issubdtype(a.dtype, np.number) or a.shape != shape \
                or not np.isfinite(a).all():
            raise ModelError(source, f"expected finite numbers of shape {shape}, got "
                                     f"{a.dtype} {a.shape}", where=f"key '{key}'")
        return a.astype(float)

    if meta.get("levels") != list(LEVELS) or meta.get("pose_dim") != POSE_DIM:
        raise ModelError(source, "pose layout differs from this program's",
                         where="key 'metadata'")
    try:
        gmm = RiemannianGMM.from_arrays({k[4:]: v for k, v in arrays.items()
                                         if k.startswith("gmm_")}, time_pose_manifold(),
                                        source)
    except ModelError as e:  # name the key as it is in the file
        raise ModelError(source, e.message, where=(e.where or "").replace(
            "key '", "key 'gmm_")) from None
    n_steps = arrays.get("ideal_times", np.zeros(0)).shape[0]
    tangent = pose_manifold().tangent_dim
    times = get("ideal_times", (n_steps,))
    means = get("ideal_means", (n_steps, POSE_DIM))
    covs = get("ideal_covariances", (n_steps, tangent, tangent))

    def calibration(prefix: str, pass_key: str) -> Calibration:
        n_demos = arrays.get(f"{prefix}_loo", np.zeros((0, 0))).shape[0]
        n_pairs = arrays.get(f"{prefix}_pairs", np.zeros((0, 0))).shape[0]
        if n_pairs == 0:
            raise ModelError(source, "no calibration pairs", where=f"key '{prefix}_pairs'")
        return Calibration(get(f"{prefix}_pairs", (n_pairs, len(LEVELS))),
                           get(f"{prefix}_loo", (n_demos, len(LEVELS))),
                           get(f"{prefix}_train", (n_demos, len(LEVELS))),
                           float(meta[pass_key]),
                           get(f"{prefix}_allowance", (len(LEVELS),)))
    classifier = None
    if meta.get("classifier") is not None:
        try:
            classifier = ErrorClassifier.from_arrays(
                {k[4:]: v for k, v in arrays.items() if k.startswith("clf_")},
                meta["classifier"])
        except (KeyError, ValueError) as e:
            raise ModelError(source, f"classifier: {e}", where="keys 'clf_*'") from None
    segments = {s: [segmentation.Segment(int(a), int(b), str(k)) for a, b, k in
                    meta["segments"][s]] for s in segmentation.STRATEGIES}
    return dict(exercise=str(meta["exercise"]), gmm=gmm, ideal_times=times, ideal_means=means,
                ideal_covariances=covs, calibration=calibration("calibration", "pass_score"),
                classifier=classifier, motion_threshold=float(meta["motion_threshold"]),
                window_seconds=float(meta["window_seconds"]), segments=segments,
                band=float(meta["band"]), meta=dict(meta.get("training") or {}),
                position_calibration=calibration("position_calibration",
                                                 "position_pass_score"),
                rest_joints=_rest_joints(meta, source))


def _rest_joints(meta: dict, source: str) -> tuple[Joint, ...]:
    """The metadata's ``rest_joints``: names of feature joints."""
    names = meta.get("rest_joints")
    known = {j.name: j for j in FEATURE_JOINTS}
    if not isinstance(names, list) or not all(isinstance(n, str) and n in known
                                              for n in names):
        raise ModelError(source, f"metadata rest_joints = {names!r}: expected names of "
                                 f"the feature joints", where="key 'metadata'")
    return tuple(known[n] for n in names)


def _read_npz(path: str | Path, source: str) -> dict[str, np.ndarray]:
    """The arrays of a model file, each header checked before its data is read, so that a
    corrupt or hostile file is refused by name and never allocates what it claims."""
    if not Path(path).is_file():
        raise ModelError(source, "no such file")
    if not zipfile.is_zipfile(path):
        raise ModelError(source, "not a model file (not an .npz archive)")
    arrays = {}
    try:
        with zipfile.ZipFile(path) as z:
            members = z.infolist()
            if sum(m.file_size for m in members) > MAX_MODEL_BYTES:
                raise ModelError(source, f"archive unpacks to more than "
                                         f"{MAX_MODEL_BYTES // 2**20} MiB")
            for member in members:
                key = member.filename.removesuffix(".npy")
                with z.open(member) as f:
                    version = np.lib.format.read_magic(f)
                    read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                                   else np.lib.format.read_array_header_2_0)
                    shape, fortran, dtype = read_header(f)
                    if dtype.hasobject:
                        raise ModelError(source, "object array (refused: no pickle)",
                                         where=f"key '{key}'")
                    nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
                    if nbytes > MAX_ARRAY_BYTES or nbytes > member.file_size:
                        raise ModelError(source, f"array header claims {nbytes} bytes, the "
                                                 f"file holds {member.file_size}",
                                         where=f"key '{key}'")
                    data = f.read(nbytes)
                if len(data) != nbytes:
                    raise ModelError(source, "array data cut short", where=f"key '{key}'")
                a = np.frombuffer(data, dtype=dtype)
                a = a.reshape(shape[::-1]).T if fortran else a.reshape(shape)
                arrays[key] = a.copy()
    except ModelError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, zlib.error, EOFError, KeyError) as e:
        raise ModelError(source, f"not a model file (unreadable npz: {e})") from None
    return arrays


def _check_metadata(meta: dict, source: str) -> None:
    """Ranges of the metadata's numbers: a value out of range is a corrupt file, named,
    not a model that misbehaves later."""
    checks = {
        "pass_score": lambda v: 0.0 <= v <= 100.0,
        "position_pass_score": lambda v: 0.0 <= v <= 100.0,
        "window_seconds": lambda v: 0.0 < v <= 10.0,
        "band": lambda v: 0.0 < v <= 1.0,
        "motion_threshold": lambda v: 0.0 <= v < 1e3,
    }
    for key, ok in checks.items():
        value = meta.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not np.isfinite(value) or not ok(value):
            raise ModelError(source, f"metadata {key} = {value!r} is out of range",
                             where="key 'metadata'")
