"""Keyframe-to-keyframe rotation error of the odometry against ground truth, per camera axis
(bench/results/vo_rotation.md).

Run: ``python bench/bench_vo_rotation.py SUITE_ROOT`` after ``make setup``, where
``SUITE_ROOT/ideal`` is the ``ideal`` suite of ``bench/bench_vo.py`` (built with ``srvo suite
ideal`` when missing). Every input of ``--size`` runs once (``srvo vo --keyframes-out``, with
``--set KEY=VALUE`` settings); then, for each pair of consecutive keyframes, the error of the
estimated relative rotation, ``R_gt⁻¹ R_est`` as a rotation vector in the first camera's
frame (x right, y down, z forward), is compared with the true relative rotation:

- *slope*: least-squares slope of the error on the true rotation, per axis. −0.004 means the
  odometry turns 0.4 % less than the camera did about that axis: a scale error of the
  rotation, which no choice of keyframes averages away.
- *offset*: the intercept (mrad per keyframe), a constant drift rate; *corr*: the correlation
  of error and true rotation; *rms*: of the error.

Why: the ATE's largest runs are in the open scene, where most points lie 50–60 m away.
Such a point's depth comes almost only from translation parallax (0.1 m between keyframes
is 2 mrad at 50 m), so a rotation error of 0.1 mrad moves its inverse depth by 5 %; a
systematic rotation error becomes a depth bias of the far points, and through them a bias of
the translation, i.e. of the scale, whenever the camera faces the far side.

``--photometric-check`` adds a test of the renderer's geometry independent of the engine:
with the true poses, the 8-pixel pattern's SSD along the epipolar line between a host frame
and the frames ``--gap`` before and after it is minimised over the inverse depth, for
high-gradient pixels of smooth true depth whose parallax is at least a pixel; the median of
(estimated / true inverse depth) is reported for points nearer and farther than 20 m. Near
1 for both: the frames and their depth maps agree, and a depth bias of the engine's far points
comes from its poses.

``--tracker-check`` runs the coarse tracker alone (``srvo._srvo.Tracker``) on pairs of frames
``--gap`` apart, from the true pose, with the true inverse depths of up to 2000 high-gradient
pixels of the reference frame, and fits the same per-axis slope to its rotation error: no slope
there means the tracker's photometric optimum is unbiased given exact depths.
"""

from __future__ import annotations

import argparse
import itertools
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy.ndimage import map_coordinates, sobel
from scipy.spatial.transform import Rotation

from bench_data import report_header, write_report  # type: ignore[import-not-found]
from bench_vo import inputs  # type: ignore[import-not-found]
from srvo.data import Sequence
from srvo.eval.associate import associate
from srvo.eval.trajectory import Trajectory, read_tum
from srvo.vo import parse_setting

# DSO's 8-pixel residual pattern (dx, dy).
PATTERN = np.array([(0, -2), (-1, -1), (1, -1), (-2, 0), (0, 0), (2, 0), (-1, 1), (0, 2)])
# Points farther than this count as far (m).
FAR_M = 20.0


def world_from_cam(traj: Trajectory) -> np.ndarray:
    """``(n, 4, 4)`` poses of a trajectory, in its order."""
    poses = np.tile(np.eye(4), (len(traj), 1, 1))
    poses[:, :3, :3] = traj.rotations()
    poses[:, :3, 3] = traj.positions
    return poses


def rotation_errors(gt: Trajectory, keyframes: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Per consecutive keyframe pair: (true relative rotation, its error), rotation vectors in
    the first camera's frame, mrad."""
    truth, est = (world_from_cam(t) for t in associate(gt, keyframes).apply(gt, keyframes))
    true_rel, errors = [], []
    for (ga, gb), (ea, eb) in zip(itertools.pairwise(truth), itertools.pairwise(est), strict=True):
        rg = (np.linalg.inv(ga) @ gb)[:3, :3]
        re = (np.linalg.inv(ea) @ eb)[:3, :3]
        true_rel.append(Rotation.from_matrix(rg).as_rotvec())
        errors.append(Rotation.from_matrix(rg.T @ re).as_rotvec())
    return 1e3 * np.array(true_rel), 1e3 * np.array(errors)


def axis_stats(true_rel: np.ndarray, errors: np.ndarray) -> list[dict[str, float]]:
    """Slope, offset, correlation and RMS of the error, per axis."""
    out = []
    for k in range(3):
        slope, offset = np.polyfit(true_rel[:, k], errors[:, k], 1)
        corr = float(np.corrcoef(true_rel[:, k], errors[:, k])[0, 1])
        rms = float(np.sqrt(np.mean(errors[:, k] ** 2)))
        out.append({"slope": float(slope), "offset": float(offset), "corr": corr, "rms": rms})
    return out


def axis_rows(run: str, count: int, true_rel: np.ndarray, errors: np.ndarray) -> list[str]:
    """The table rows of one run, one per axis (printed as they are made)."""
    rows = []
    for k, st in enumerate(axis_stats(true_rel, errors)):
        true_rms = float(np.sqrt(np.mean(true_rel[:, k] ** 2)))
        rows.append(
            f"| {run} | {count} | {'xyz'[k]} | {true_rms:.1f} | {st['slope']:+.4f} "
            f"| {st['offset']:+.3f} | {st['corr']:+.2f} | {st['rms']:.3f} |"
        )
        print(rows[-1], flush=True)
    return rows


def photometric_depth_ratios(
    folder: Path, host: int, gap: int, *, samples: int = 3000, seed: int = 0
) -> dict[str, list[float]]:
    """Estimated / true inverse depth of near and far pixels of ``host``, from the true poses."""
    seq = Sequence(folder)
    if seq.groundtruth is None:
        raise ValueError(f"{folder}: no ground truth")
    cam = seq.calibration.camera  # the ideal suite's renders are undistorted pinhole frames
    fx, fy, cx, cy = cam.fx, cam.fy, cam.cx, cam.cy
    gt = world_from_cam(seq.groundtruth)  # one pose per frame
    image = seq.frame(host).astype(np.float64)
    depth = np.load(folder / "depth" / f"{host:05d}.npy").astype(np.float64)
    grad2 = (sobel(image, 1) / 8) ** 2 + (sobel(image, 0) / 8) ** 2
    vs, us = np.nonzero(grad2 > 100)
    keep = (us >= 8) & (us < image.shape[1] - 8) & (vs >= 8) & (vs < image.shape[0] - 8)
    us, vs = us[keep], vs[keep]
    pick = np.random.default_rng(seed).choice(len(us), min(samples, len(us)), replace=False)
    ratios: dict[str, list[float]] = {"near": [], "far": []}
    factors = np.linspace(0.5, 1.5, 201)
    for target in (host - gap, host + gap):
        if not 0 <= target < len(gt):
            continue
        other = seq.frame(target).astype(np.float64)
        rel = np.linalg.inv(gt[target]) @ gt[host]
        rot, trans = rel[:3, :3], rel[:3, 3]
        for k in pick:
            u, v = int(us[k]), int(vs[k])
            z = depth[v, u]
            window = depth[v - 3 : v + 4, u - 3 : u + 4]
            if not np.isfinite(z) or window.min() < 0.9 * z or window.max() > 1.1 * z:
                continue  # a depth edge: the pattern mixes two surfaces
            pu, pv = u + PATTERN[:, 0], v + PATTERN[:, 1]
            colors = image[pv, pu]
            rays = np.stack([(pu - cx) / fx, (pv - cy) / fy, np.ones(len(pu))], axis=1) @ rot.T
            # Parallax of the true depth against infinity, at the centre pixel (px).
            at_inf, at_gt = rays[4], rays[4] + trans / z
            parallax = np.hypot(
                fx * (at_gt[0] / at_gt[2] - at_inf[0] / at_inf[2]),
                fy * (at_gt[1] / at_gt[2] - at_inf[1] / at_inf[2]),
            )
            if parallax < 1.0:
                continue
            points = rays[None, :, :] + trans[None, None, :] * (factors[:, None, None] / z)
            uu = fx * points[..., 0] / points[..., 2] + cx
            vv = fy * points[..., 1] / points[..., 2] + cy
            sampled = map_coordinates(other, [vv.ravel(), uu.ravel()], order=1, mode="nearest")
            energy = ((sampled.reshape(uu.shape) - colors[None, :]) ** 2).sum(axis=1)
            best = int(np.argmin(energy))
            if 0 < best < len(factors) - 1:  # a minimum inside the searched range
                ratios["far" if z > FAR_M else "near"].append(float(factors[best]))
    return ratios


def tracker_rotation_errors(
    folder: Path, gap: int, *, step: int = 6, samples: int = 2000, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """The tracker alone, exact depths, started at the truth: (true rotation, error), mrad."""
    from srvo import _srvo

    seq = Sequence(folder)
    if seq.groundtruth is None:
        raise ValueError(f"{folder}: no ground truth")
    cam = seq.calibration.camera
    tracker = _srvo.Tracker(cam)
    gt = world_from_cam(seq.groundtruth)  # one pose per frame
    rng = np.random.default_rng(seed)
    true_rel, errors = [], []
    for ref in range(10, len(gt) - gap - 10, step):
        image = seq.frame(ref)
        depth = np.load(folder / "depth" / f"{ref:05d}.npy").astype(np.float64)
        grad2 = (sobel(image.astype(np.float64), 1) / 8) ** 2
        grad2 += (sobel(image.astype(np.float64), 0) / 8) ** 2
        vs, us = np.nonzero(grad2 > 64)
        keep = (us > 4) & (us < image.shape[1] - 5) & (vs > 4) & (vs < image.shape[0] - 5)
        keep &= np.isfinite(depth[vs, us]) & (depth[vs, us] > 0)
        us, vs = us[keep], vs[keep]
        if len(us) < 300:
            continue
        pick = rng.choice(len(us), min(samples, len(us)), replace=False)
        points = np.stack([us[pick], vs[pick]], axis=1).astype(np.float64)
        truth = np.linalg.inv(gt[ref + gap]) @ gt[ref]  # target from reference
        result = tracker.track(
            image, points, 1.0 / depth[vs[pick], us[pick]], seq.frame(ref + gap), initial=truth
        )
        est = np.asarray(result.target_from_reference)
        true_rel.append(Rotation.from_matrix(truth[:3, :3]).as_rotvec())
        errors.append(Rotation.from_matrix(truth[:3, :3].T @ est[:3, :3]).as_rotvec())
    return 1e3 * np.array(true_rel), 1e3 * np.array(errors)


def run_keyframes(folder: Path, settings: list[tuple[str, object]], tmp: Path) -> Path:
    """``srvo vo`` on ``folder``; the keyframe trajectory's path."""
    kf = tmp / f"{folder.parent.name}_kf.txt"
    cmd = [sys.executable, "-m", "srvo", "vo", str(folder), "--out", str(tmp / "t.txt")]
    cmd += ["--keyframes-out", str(kf), "--json"]
    for key, value in settings:
        cmd += ["--set", f"{key}={json.dumps(value)}"]
    subprocess.run(cmd, check=True, capture_output=True)
    return kf


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", type=Path, help="folder holding the ideal suite (ROOT/ideal)")
    parser.add_argument("--size", default="640x480", help="input size to run (default 640x480)")
    parser.add_argument("--set", dest="settings", type=parse_setting, action="append", default=[])
    parser.add_argument("--photometric-check", action="store_true")
    parser.add_argument("--tracker-check", action="store_true")
    parser.add_argument("--gap", type=int, default=8, help="frames between host and targets")
    parser.add_argument(
        "--out", type=Path, default=Path(__file__).parent / "results" / "vo_rotation.md"
    )
    args = parser.parse_args()
    suite = args.root / "ideal"
    if not (suite / "manifest.json").exists():
        subprocess.run([sys.executable, "-m", "srvo", "suite", "ideal", str(suite)], check=True)
    folders = [f for f in inputs(suite) if f.parent.name.endswith(args.size)]
    if not folders:
        parser.error(f"no {args.size} input in {suite}")

    lines = report_header(
        "Keyframe rotation error per axis",
        "python bench/bench_vo_rotation.py " + " ".join(sys.argv[1:]),
    )
    lines += [
        "",
        "Per run, per camera axis (x right: pitch, y down: yaw, z forward: roll): the slope of "
        "the keyframe-to-keyframe rotation error on the true rotation (−0.004: turns 0.4 % too "
        "little), its offset (mrad per keyframe), their correlation and the error's RMS (mrad). "
        "*true rms*: the true rotation per keyframe (mrad).",
        "",
        "| run | keyframes | axis | true rms | slope | offset | corr | error rms |",
        "|---|---|---|---|---|---|---|---|",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        for folder in folders:
            kf = run_keyframes(folder, args.settings, Path(tmp))
            gt = Sequence(folder).groundtruth
            if gt is None:
                raise SystemExit(f"{folder}: no ground truth")
            true_rel, errors = rotation_errors(gt, read_tum(kf))
            lines += axis_rows(folder.parent.name, len(true_rel) + 1, true_rel, errors)
    if args.photometric_check:
        lines += [
            "",
            f"Photometric inverse depth with the true poses (host frames 60, 120, 180, 240; "
            f"targets ±{args.gap} frames): median estimated / true, points within / beyond "
            f"{FAR_M:.0f} m.",
            "",
            "| run | near points | near median | far points | far median |",
            "|---|---|---|---|---|",
        ]
        for folder in folders:
            pooled: dict[str, list[float]] = {"near": [], "far": []}
            for host in (60, 120, 180, 240):
                for key, values in photometric_depth_ratios(folder, host, args.gap).items():
                    pooled[key] += values

            def median(v: list[float]) -> str:
                return f"{np.median(v):.4f}" if v else "–"

            lines.append(
                f"| {folder.parent.name} | {len(pooled['near'])} | {median(pooled['near'])} "
                f"| {len(pooled['far'])} | {median(pooled['far'])} |"
            )
            print(folder.parent.name, {k: median(v) for k, v in pooled.items()}, flush=True)
    if args.tracker_check:
        lines += [
            "",
            f"The tracker alone with exact depths, started at the true pose, frame pairs "
            f"{args.gap} apart (every 6th frame as reference): its rotation error per axis.",
            "",
            "| run | pairs | axis | true rms | slope | offset | corr | error rms |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for folder in folders:
            true_rel, errors = tracker_rotation_errors(folder, args.gap)
            lines += axis_rows(folder.parent.name, len(true_rel), true_rel, errors)
    write_report(args.out, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
