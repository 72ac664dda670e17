"""Running an estimator on targets: timing, and turning every failure into a recorded reason."""

from __future__ import annotations

import csv
import dataclasses
import json
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from binpick.perception.estimator import PoseEstimator
from binpick.perception.types import PoseEstimate, Target
from binpick.sim.observation import Capture, Observation, sensor_view

MIN_VISIB_FRACT = 0.1  # BOP19: targets are instances with at least 10 % visible


@dataclass
class TargetResult:
    """The outcome of one estimator call: a pose, or the reason there is none."""

    scene_id: int
    im_id: int
    obj_id: int
    instance_id: int
    name: str
    T_cam_obj: np.ndarray | None
    score: float
    time: float
    reason: str | None = None

    @property
    def estimated(self) -> bool:
        return self.T_cam_obj is not None

    def as_row(self) -> ResultRow | None:
        """The BOP result row of this estimate (None when there is no pose), for in-memory scoring."""
        if self.T_cam_obj is None:
            return None
        return ResultRow(self.scene_id, self.im_id, self.obj_id, self.score, self.T_cam_obj, self.time)


def uses_ground_truth(estimator: PoseEstimator) -> bool:
    """Whether the estimator declares that it needs the true pose (the oracles)."""
    return bool(getattr(estimator, "uses_ground_truth", False))


def estimate_target(
    estimator: PoseEstimator, obs: Observation | Capture, target: Target
) -> tuple[PoseEstimate | None, float, str | None]:
    """Call the estimator safely: (estimate or None, seconds, reason when None). The estimator gets the
    sensor observation only (never a Capture's ground truth) and the target, whose true pose only an
    estimator that declares `uses_ground_truth` (an oracle) sees: this is the one door for it. Given a
    Capture, an oracle's target without a true pose gets the true pose of the object its segment covers
    most in that frame."""
    if not uses_ground_truth(estimator):
        target = dataclasses.replace(target, T_cam_obj_true=None)
    elif target.T_cam_obj_true is None and isinstance(obs, Capture):
        covered, _ = obs.truth.covered(np.asarray(target.mask, dtype=bool))
        if covered is None:
            return (
                None,
                0.0,
                "the segment covers no object (a false detection): an oracle has no true pose for it",
            )
        T_cam_obj_true = np.linalg.inv(obs.T_world_cam) @ obs.truth.poses[covered]
        target = dataclasses.replace(target, T_cam_obj_true=T_cam_obj_true)
    obs = sensor_view(obs)
    if not target.mask.any():
        return None, 0.0, "empty mask"
    if not np.any(obs.depth[target.mask] > 0):
        return None, 0.0, "no valid depth in the mask"
    start = time.perf_counter()
    try:
        estimate = estimator.estimate(obs, target)
    except Exception as error:
        return None, time.perf_counter() - start, f"estimator raised {type(error).__name__}: {error}"
    elapsed = time.perf_counter() - start
    if estimate is None:
        return None, elapsed, "estimator returned no pose"
    if not isinstance(estimate, PoseEstimate):
        return None, elapsed, f"estimator returned a {type(estimate).__name__}, not a PoseEstimate"
    pose = np.asarray(estimate.T_cam_obj, dtype=np.float64)
    if pose.shape != (4, 4) or not estimate.is_finite():
        return None, elapsed, "estimator returned a non-finite or malformed pose"
    rotation = pose[:3, :3]
    if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-3) or np.linalg.det(rotation) < 0:
        return None, elapsed, "estimator returned a rotation that is not orthonormal"
    if estimate.runtime <= 0:
        estimate.runtime = elapsed
    return estimate, elapsed, None


def run_on_dataset(
    estimator: PoseEstimator,
    dataset,
    limit: int | None = None,
    progress: bool = True,
    segmenter=None,
) -> Iterator[TargetResult]:
    """Estimate the objects of every image, yielding results as they come. Without a `segmenter`, every
    BOP19 target (visib_fract >= 0.1) is estimated in its ground-truth mask (perfect localisation);
    with one, every detection is estimated with the object it was identified as, among the objects the
    image lists (BOP's "objects present"), and scored as a BOP result of that object."""
    images = list(dataset.images())
    if limit is not None:
        images = images[:limit]
    label = estimator.name if segmenter is None else f"{estimator.name} on {segmenter.name}"
    for scene_id, im_id in tqdm(images, desc=label, unit="img", disable=not progress):
        obs, truths = dataset.load(scene_id, im_id)
        if segmenter is not None:
            yield from _run_on_detections(estimator, segmenter, dataset, obs, truths, scene_id, im_id)
            continue
        for truth in truths:
            if truth.visib_fract is not None and truth.visib_fract < MIN_VISIB_FRACT:
                continue
            ids = (scene_id, im_id, truth.obj_id, truth.instance_id, truth.name)
            try:
                model = dataset.model(truth.obj_id)
            except Exception as error:  # a missing or broken model is recorded, never fatal
                yield TargetResult(*ids, None, 0.0, 0.0, f"model could not be loaded: {error}")
                continue
            target = Target(
                mask=obs.mask == truth.instance_id,
                model=model,
                obj_id=truth.obj_id,
                T_cam_obj_true=truth.T_cam_obj,  # estimate_target passes it to oracles only
            )
            yield _result(ids, *estimate_target(estimator, obs, target))


def _result(ids: tuple, estimate: PoseEstimate | None, elapsed: float, reason: str | None) -> TargetResult:
    if estimate is None:
        return TargetResult(*ids, None, 0.0, elapsed, reason)
    pose = np.asarray(estimate.T_cam_obj, dtype=np.float64)
    return TargetResult(*ids, pose, float(estimate.score), float(estimate.runtime), reason)


def _run_on_detections(estimator, segmenter, dataset, obs, truths, scene_id: int, im_id: int):
    from binpick.perception.segmentation.segmenter import segment_frame

    ids_by_name = {name: obj_id for obj_id, name in dataset.names.items()}
    catalogue = []
    for truth in truths:
        try:
            catalogue.append(dataset.model(truth.obj_id))
        except Exception as error:
            yield TargetResult(
                scene_id,
                im_id,
                truth.obj_id,
                truth.instance_id,
                truth.name,
                None,
                0.0,
                0.0,
                f"model could not be loaded: {error}",
            )
    if not catalogue:
        return
    try:
        detections = segment_frame(segmenter, obs, catalogue)
    except Exception as error:  # recorded against the image, never fatal
        yield TargetResult(
            scene_id, im_id, 0, 0, "", None, 0.0, 0.0, f"segmenter raised {type(error).__name__}: {error}"
        )
        return
    by_instance = {t.instance_id: t for t in truths}
    for detection in detections:
        under = np.bincount(obs.mask[detection.mask], minlength=1)
        under[0] = 0
        covered = by_instance.get(int(under.argmax())) if under.max() > 0 else None
        obj_id = ids_by_name.get(detection.name, 0)
        target = Target(
            mask=detection.mask,
            model=detection.model,
            obj_id=obj_id,
            T_cam_obj_true=covered.T_cam_obj if covered else None,  # oracles only: the covered object's
        )
        ids = (scene_id, im_id, obj_id, covered.instance_id if covered else 0, detection.name)
        yield _result(ids, *estimate_target(estimator, obs, target))


CSV_FIELDS = ["scene_id", "im_id", "obj_id", "score", "R", "t", "time"]


def failures_path(results_csv: Path) -> Path:
    return Path(results_csv).with_suffix(".failures.jsonl")


def write_results(results: Iterable[TargetResult], path: str | Path) -> tuple[int, int]:
    """BOP results CSV (R row-major, t in mm, time = this target's seconds), appended and flushed per row;
    targets without a pose go to `<name>.failures.jsonl` with their reason. Returns (estimated, failed)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    estimated = failed = 0
    with open(path, "w", newline="") as handle, open(failures_path(path), "w") as failures:
        writer = csv.writer(handle)
        writer.writerow(CSV_FIELDS)
        for result in results:
            if result.T_cam_obj is None:
                failures.write(
                    json.dumps(
                        {
                            "scene_id": result.scene_id,
                            "im_id": result.im_id,
                            "obj_id": result.obj_id,
                            "instance_id": result.instance_id,
                            "name": result.name,
                            "reason": result.reason,
                            "time": result.time,
                        }
                    )
                    + "\n"
                )
                failures.flush()
                failed += 1
                continue
            rotation = " ".join(f"{v:.8f}" for v in result.T_cam_obj[:3, :3].reshape(-1))
            translation = " ".join(f"{v:.4f}" for v in result.T_cam_obj[:3, 3] * 1000)
            writer.writerow(
                [
                    result.scene_id,
                    result.im_id,
                    result.obj_id,
                    f"{result.score:.6f}",
                    rotation,
                    translation,
                    f"{result.time:.4f}",
                ]
            )
            handle.flush()
            estimated += 1
    return estimated, failed


@dataclass
class ResultRow:
    scene_id: int
    im_id: int
    obj_id: int
    score: float
    T_cam_obj: np.ndarray
    time: float


def read_results(path: str | Path) -> list[ResultRow]:
    """Rows of a BOP results CSV (translations converted to metres)."""
    rows = []
    with open(path, newline="") as handle:
        for line_no, row in enumerate(csv.DictReader(handle), start=2):
            try:
                pose = np.eye(4)
                pose[:3, :3] = np.array(row["R"].split(), dtype=np.float64).reshape(3, 3)
                pose[:3, 3] = np.array(row["t"].split(), dtype=np.float64) / 1000.0
                rows.append(
                    ResultRow(
                        int(row["scene_id"]),
                        int(row["im_id"]),
                        int(row["obj_id"]),
                        float(row["score"]),
                        pose,
                        float(row.get("time") or -1),
                    )
                )
            except (KeyError, ValueError) as error:
                raise ValueError(f"{path}:{line_no}: not a BOP result row ({error})") from error
    return rows
