"""``python -m fusion.benchmark report``: docs/RESULTS.md regenerated from the runs' JSON.

Every table comes from a JSON file that a command wrote, and carries that command, the
machine, the date and the commit beside it. Runs that are absent are listed with the
command that makes them; nothing is typed in by hand. The JSON files and the plots are
copied to ``docs/results-json/`` and ``docs/figures/`` beside the document.
"""
from __future__ import annotations

import json
from pathlib import Path

__all__ = ["RUNS", "render", "main"]

#: (title, JSON file, the command that writes it, what kind of figure it is)
RUNS = (
    ("Positioning on the simulated `car` (paper scale), labels and route from GNSS", "runs/car-forest/report.json",
     "bash scripts/main.sh", "simulated"),
    ("The same with the simulator's exact labels and route (oracle)", "runs/car-forest-truth/report.json",
     "python -m fusion.pipeline --truth-labels", "simulated"),
    ("The same with the 1D CNN segmentor (the paper's schedule: up to 200 epochs, early stopping)",
     "runs/bench-car-cnn/report.json", "python -m fusion.benchmark positioning --segmentor cnn", "simulated"),
    ("One car: `car-one` (20 drives of one car on the `car` route; 14 to train, 2 to tune, 4 to test), "
     "axle echo 'auto', which reads it here", "runs/car-one/report.json",
     "python -m fusion.pipeline --scenario car-one", "simulated"),
    ("The same without the axle echo", "runs/car-one-echo-off/report.json",
     "python -m fusion.pipeline --scenario car-one --axle-echo off", "simulated"),
    ("Smooth low-rate input: every drive (training, tuning, test) low-passed at 1 Hz and resampled to 10 Hz "
     "(`car`), as a logger of pre-filtered data records", "runs/car-forest-10hz-lp1/report.json",
     "python -m fusion.pipeline --resample-hz 10 --lowpass-hz 1 --out runs/car-forest-10hz-lp1", "simulated"),
    ("Positioning on the simulated `scooter`", "runs/scooter-forest/report.json",
     "python -m fusion.pipeline --scenario scooter", "simulated"),
    ("Unseen vehicles: `car`, the last 3 cars never trained on", "runs/bench-car-forest-unseen3/report.json",
     "python -m fusion.benchmark positioning --unseen-vehicles 3", "simulated"),
    ("The user's own drives: leave-one-drive-out on a folder of exports (8 simulated `car-quick` exports, "
     "nothing but the exports read; the folder: `python -m fusion.sim --scenario car-quick --drives 8 --out SIM`, "
     "then `mkdir DIR; cp -r SIM/car-quick-*/drives/d00?-car?-? DIR/`, the exports without their truth files)",
     "runs/own-sim/report.json",
     "python -m fusion.benchmark positioning --data DIR --out runs/own-sim.json", "simulated exports"),
    ("Error against the number of segments N and the window length (`car-quick`, untuned)",
     "runs/sweep-car-quick.json", "python -m fusion.benchmark sweep --out runs/sweep-car-quick.json", "simulated"),
    ("One training drive, untuned (`car-one`): how the held-out real pair is run", "runs/one-drive-car-one.json",
     "python -m fusion.benchmark one-drive --out runs/one-drive-car-one.json", "simulated"),
    ("The same on `car-quick` (1.5 km, four cars; the test drives mostly of the other three)",
     "runs/one-drive-car-quick.json",
     "python -m fusion.benchmark one-drive --scenario car-quick --drives 0,1,2 --out runs/one-drive-car-quick.json",
     "simulated"),
    ("Error against delay: fixed-lag smoothing (`car`)", "runs/delay-car.json",
     "python -m fusion.benchmark delay --scenario car --out runs/delay-car.json", "simulated"),
    ("Off the route, a gap, wrong windows: the on-route chance and recovery (`car`)", "runs/recovery-car.json",
     "python -m fusion.benchmark recovery --scenario car --model runs/car-forest/model --out runs/recovery-car.json",
     "simulated"),
    ("Routes and training labels from GNSS", "runs/gnss-labels-car.json",
     "python -m fusion.benchmark gnss-labels --scenario car --out runs/gnss-labels-car.json",
     "simulated; the second difference also real"),
    ("Dead reckoning on the five real Győr recordings against their GNSS", "runs/real-dr.json",
     "python -m fusion.benchmark real-dr --out runs/real-dr.json", "real"),
    ("P's levelling: how far its gravity estimate strays from the stops' gravity",
     "runs/gravity-drift-car-quick.json",
     "python -m fusion.benchmark gravity-drift --scenario car-quick --seed 5 --out runs/gravity-drift-car-quick.json",
     "simulated"),
    ("Speed of the fusion on one core", "runs/filter-speed.json",
     "python -m fusion.benchmark filter-speed --out runs/filter-speed.json", "timing"),
    ("How alike two drives' vibration envelopes are (road-profile realism)", "runs/envelope-car.json",
     "python -m fusion.benchmark envelope --scenario car --out runs/envelope-car.json",
     "simulated, beside the held-out real pair's figures"),
    ("Speed of P and of the strapdown mechanization (1 h at 200 Hz), beside python-ins", "runs/strapdown.json",
     "python -m fusion.benchmark strapdown --out runs/strapdown.json", "synthetic samples; speed only"),
    ("Hostile reader run on a real export", "runs/hostile-real.json",
     "python -m fusion.benchmark hostile --cases 1000 --real ../shared/data/phyphox-car-gyor/rsq_q3-01 "
     "--out runs/hostile-real.json", "real file, mutated"),
)

INTRO = """# Measured results

Regenerated by `python -m fusion.benchmark report` from the JSON that each command below wrote;
each table names its command, machine, date and commit. No recording of repeated real drives
exists offline here, so every positioning figure is **simulated** (`fusion.sim`; each table names
the simulator version it was made with; the current one is SIM_VERSION {sim});
the **real** figures are the dead reckoning against GNSS on five real phyphox recordings, the
GNSS time structure and the hostile-file run on real exports. Figures the held-out checks measure
on real repeated drives are in `../shared/HELD_OUT.md`, not here.

Session 28 (commits 39791da, 2fa10d5; every simulated table but the CNN's, the filter's speed and the real
exports' made at 2fa10d5, on SIM_VERSION 10). Two changes to what the joint filter does with what it has. The
position reported is the posterior median (`s_m`; the mean is `s_mean_m`, and the ±2σ band stays about it): it
minimises the expected distance error, and where the belief has two modes it stays in the heavier one, where
the mean fell between them. And the dead reckoning's level is heard about once per reading
(`JointFilterConfig.level_per_reading`, chosen by `tune` on the held-out drives): between two readings (a stop,
a turn's speed, an echo) its error is one drift, such as a grade's, and heard at every window as news it made the
filter follow the drift with a band that did not see it (traced on the car's d009, whose speed drifted 5.4 -> 3.2
m/s until a look-alike segment 2 km back took 61 % of the belief, and on an unseen car 140 m ahead at ±14 m).
Session 27 -> 28: `car` ours 12.6 -> 8.2 m (max 535 -> 101 m; smoothed 4.6 -> 3.7 m; ±2σ 95 -> 95 %); unseen
vehicles 13.8 -> 12.3 m (±2σ 91 -> 93 %, in the goal now; max 946 -> 873 m); `car-one` 9.7 -> 7.7 m; without its
echo 12.1 -> 9.4 m; the scooter 18.3 -> 14.6 m (smoothed 11.4 -> 9.4 m; its validation drives chose another
floor, pull and road-profile gain with the median; no control, so the level switch does nothing there); one
training drive, untuned, 19.2 -> 14.8 m; the folder of own drives 9.0 -> 8.7 m; smooth 10 Hz input 10.0 -> 8.5 m,
but its worst window 578 -> 1051 m, and with true labels 12.9 -> 10.9 m but 537 -> 1533 m: where a far look-alike
mode holds most of the mass for a few windows (seven on the true labels' d014, a segment 3 km back) the median is
there, where the mean was part of the way. The main job's
`car-quick` keeps hearing the level at every window (its validation drives: 6.0 against 6.5 m).

Session 27 (commits 55c5795, 521f0c6, 31222e7, 13f20aa; every simulated table made at 31222e7 on SIM_VERSION 10 but the
CNN's and the timings, which say where they ran; the real exports' table is the same at 13f20aa). The simulated
roads now climb and descend (`fusion.sim.road.draw_vertical_profile`: a smooth random grade of 0.2-0.7 % sd per
route, changing over 120 m; the `car` route's is 0.53 %). The world had been flat, an easy mode for dead
reckoning: the forward specific force less the GNSS speed's derivative, averaged over 30 s blocks while
moving, spread by a median 0.014 m/s² on ten simulated `car` test drives against 0.044 on the five real Győr
exports (a flat town; 0.012-0.127); with the grade 0.041-0.063 on six of them (`fusion.sim.realism.slow_forward_error`,
a column of `python -m fusion.benchmark realism`). Every simulated positioning figure got worse: SIM_VERSION
9 -> 10, `car` ours 4.3 -> 12.6 m (max 70 -> 535 m; smoothed 2.6 -> 4.6 m; its ±2σ 98.1 -> 95 %, in the goal
now), the along-route dead reckoning 20.5 -> 86.0 m, the road-profile match with it 5.2 -> 14.5 m, the front
end's speed RMS error 0.71 -> 1.09 m/s (RMS(error / σ) 0.55 -> 0.63); unseen vehicles 4.8 -> 13.8 m (±2σ
98.8 -> 91 %); `car-one` 5.0 -> 9.7 m; the scooter 14.2 -> 18.3 m (smoothed 10.6 -> 11.4 m; its front end's
RMS(error / σ) 0.63 -> 0.71); one training drive, untuned, 11.4 -> 19.2 m; the folder of own drives 8.4 -> 9.0 m.
That is the simulator catching up with the real world, where the held-out real pair's dead reckoning
and fusion lose most: what is left to do is an inertial half that holds on a road with grades. And the speed
filter keeps a state below zero once a reading has set the speed's level (only the speed reported is held at
zero), so that the next reading teaches the bias the whole drift: the real export rsq_q3-01's front end holds
8.6-11 m/s after its turn at 70 s instead of drifting to 2.5 m/s (0.44 -> 0.55 of the GNSS distance), test-00
0.95 -> 0.99; the batch dead reckoning with the axle echo of rsq_q1-00 loses by the same rule (1.06 -> 1.12),
its first echo readings having locked onto a wrong peak.

Session 26 (commits f038bcf, d43330e; the tables of `car`, `car-one` with the echo, the scooter, unseen vehicles
and the real exports made at d43330e, the others where they ran). An accelerometer at its full scale
(`strapdown/saturation.py`): on the simulated scooter the phone's axis nearest the vertical clips at 8 g on up
to 12 % of the samples of a sidewalk stretch at 7 m/s; the loss is one-signed, so the stretch's mean specific
force is wrong (its magnitude 9.30-9.56 m/s² instead of 9.86), and test drive d031's forward force ran 0.3-0.7
m/s² off for 10-15 s at a constant speed: its speed 7 m/s too high with a sigma of 1.7 m/s. Each axis and side's
full scale is read from the data (an exact repeat of the largest value it has read, at least 4 g), and where
samples clip the speed's prediction widens by their share, as much as their axis points forward
(`SpeedFilter.SAT_FORCE_MPS2`). And the stillness detector reads the high-passed rotation where three times
its gyroscope floor passes the cap (it waited for the floor itself to pass it: the scooter's d031 and d059, floors
of 0.030 rad/s, saw none of their stops). The scooter's front end, against the truth: speed RMS error 1.83 ->
1.22 m/s, RMS(error / σ) 0.97 -> 0.63, its speed unknown in 4.0 -> 0.5 % of the moving windows; along-route
dead reckoning 34.2 -> 32.3 m; ours on its validation drives 19.9 -> 17.7 m, but on its eight test drives 13.9
-> 14.2 m (d031 20.7 -> 31.0 m, the others 7.3-17.5 m), smoothed 12.1 -> 10.6 m. Nothing clips on the real Győr
exports (at most 1.5 g) and none is switched: the real-export table is the same to the last digit; `car` and
`car-one` too (a few samples of a simulated car reach 8 g), but for the fifth digit of the free strapdown rows: the
pipeline now measures along the route as read back from the model folder (6b04bd9; 8 decimals of a degree).

Session 25 (commits e17f87a, 3f1ac0b, 6d091ae; the tables of `car`, the scooter, unseen vehicles,
`car-one` (both), one training drive, the folder of own drives, true labels, the delays, the recovery and the real exports
made at 6d091ae, where they ran (each names its commit); the smooth low-rate table at 6d091ae, the CNN's at c7781af (the same
fusion as 02df0b1), the filter's speed at 6d091ae). A speed whose level no reading has set is now unknown: the dead
reckoning's speed is the integrated force from a guess of 0 m/s until a stop, a turn's speed or an axle echo sets it
(`SpeedFilter.level_known`), and on the real export rsq_q3-01 at 10 Hz after a 1 Hz low-pass none came in 108 s: the
front end said 0-4 m/s (sd 15-25) while the car drove 9-10 m/s, and the joint filter took it as a reading (on the tiny
test campaign, 40 cruising windows so fed: its speed 1.1 m/s low, its position 29 m off, against 0.2 m/s and 18 m
with the speed unknown). An unknown speed is now no evidence at all (no speed likelihood, no control, and the
road-profile stretch laid out by the filter's own speed: laid out at the guess, a reading of 0 against 25 m/s moved
the track by up to 310 m). Ours, 02df0b1 -> 6d091ae: `car` 4.09 -> 4.28 m (max 68 -> 70 m; smoothed 2.52 -> 2.59 m),
unseen vehicles 4.57 -> 4.80 m (smoothed 2.58 -> 2.57 m), the scooter 14.49 -> 13.88 m, `car-quick` (no table below)
5.9 -> 5.5 m (smoothed 2.9 -> 3.2 m), `car-one` 4.92 -> 5.00 m (echo off 3.96 -> 4.27 m), true labels 4.04 ->
4.25 m, the folder of own drives 8.0 -> 8.4 m, one training drive on `car-one` 11.0 -> 11.4 m and on `car-quick`
12.3 -> 13.6 m; the ±2σ bands `car` 98.1 %, unseen 98.8 %, scooter 96.8 %. So the simulated cars lose 0.2-0.4 m
(1.3 m with one training drive): they all begin at rest, where the guess of 0 m/s was right, and a drive that sets
off before the stillness detector has flagged it now has no speed, nor the dead reckoning's changes as a control,
until its first stop or firm turn. What would keep those (the changes of a dead reckoning whose level is unknown
but whose sign is known, as the control) is not done. The rule is for real drives that set off rolling (all five
Győr exports do) and for smooth or low-rate data. New: `python -m fusion.pipeline --resample-hz 10
--lowpass-hz 1` (every drive degraded first; the table below): `car` ours 6.6 m (smoothed 3.0 m), the road-profile
match 8.8 m, the segment HMM 105 m; what carries it is the road's long waves, which the simulator shares across
the lane (no real repeated drive here says whether real roads give as much). The CNN at the paper's schedule:
4.4 m (smoothed 2.5 m; 6.1 m at eee12c4).

Session 24 (commits 430c96a, cf4871f, 02df0b1; every table below made at 02df0b1, the filter's
speed at 5d8b3db, but the CNN's, the levelling's, the strapdown's and the hostile run's). The
filters moved their state from one window's centre to the next by the speed of the later
window, the dead reckoning's mean over that window: a speed one second after the step's
middle, so every braking made too little distance and every start too much (at a stop from 12
m/s, 12 m short; the simulated car's estimates sat 4.3 m behind the truth at its stops, 3 m
behind in braking, 1.5 m ahead in accelerating, 20 validation and test drives). Each window's
speed is now the mean over the step, from the last window's centre to its own
(`fusion.frontend`). And the joint filter's speed, a random walk, trailed every change it was
told of (2.2 m/s fast in braking beyond 1 m/s², 1.3 m/s slow in accelerating; RMS 1.26 m/s
against its input's 0.69 m/s): the dead reckoning's change of speed from one window to the next
is now a control input, with a walk of 0.15 m/s² about it, 10 % of 0.75 m/s² and 3 % of 3 m/s²
(`JointFilterConfig.control_*`, the wide share grounded in the real exports' changes against
GNSS; `tune` tries 0, 0.15 and 0.4), widened by the variance the dead reckoning's sd lost over
the step (a correction, not motion), and none across a dead reckoning begun again (02df0b1,
after a review: a restart from 0 m/s had stopped the filter). Ours, 42232eb -> 02df0b1: `car`
5.49 -> 4.09 m (max 84 -> 68 m; smoothed 5.03 -> 2.52 m), unseen vehicles 5.98 -> 4.57 m
(smoothed 2.58 m), the scooter 14.97 -> 14.49 m (its validation drives chose no control),
`car-quick` (no table below) 6.0 -> 5.9 m (smoothed 5.35 -> 2.9 m), `car-one` 6.47 -> 4.92 m
(echo off 5.38 -> 3.96 m), true labels 6.58 -> 4.04 m (max 363 m), the folder of own drives 12.3 -> 8.0 m,
one training drive on `car-one` 11.6 -> 11.0 m and on `car-quick` 13.7 -> 12.3 m; but the untuned
sweep at N = 10..160 21.2 / 15.1 / 10.4 / 9.6 / 8.1 -> 26.0 / 15.5 / 11.1 / 9.8 / 7.4 m (smoothed
5.3-3.8 m). At cf4871f, before the review's guards, `car` was 4.00 m, `car-quick` 5.2 m and the
scooter 15.8 m (the tie rule kept the control there). The fixed lags now do what a smoother
should: `car` 4.1 / 3.9 / 3.7 / 3.3 / 2.9 m at K = 0 / 1 / 2 / 5 / 10 windows, 2.5 m smoothed
(session 23's lags of one and two windows were worse than the filter: that was
this model error). The ±2σ bands: `car` 98.0 %,
unseen 98.8 %, scooter 97.5 %, `car-quick` 95.2 % (the 5-95 % quantiles 96.5 / 97.0 / 88.9 / 89.8
%). Not changed: the front end's speed sigma is still twice its error on the simulator
(RMS(error / σ) 0.55 on `car`; the real exports 0.2-1.4).

Session 23 (commits 74b9c3e, 0040522, 42232eb; every table below made at 42232eb but the CNN's,
the levelling's, the strapdown's and the hostile run's). Three changes to the joint filter's
model. (1) The pull towards the route's speed profile is weighted each window by what the dead
reckoning does not know, `r² / (r² + 8²)` of its speed sd `r` (all of it where the front end
has no speed): at full rate it cost wherever the dead reckoning held. (2) The speed's random walk
is 0.5 m/s² with a 3 % share of 3 m/s², not 1 m/s²: the five real exports' GNSS speed changes by
0.68 m/s² RMS over 2 s while moving, 5.4 % of the steps beyond 1.5 m/s² (the simulator's drives:
1.00 m/s² and 17.9 %, more aggressive than real ones; the routes-from-GNSS table below). (3) The
road-profile map learns how vibration grows with speed (the log envelope's slope in log speed,
0.73 on `car`) and takes it out of the map and of every stretch: a stretch driven through a
slow-down had matched where the map's drives slowed down, and one `car` test drive's belief split
900 m along the route after a stop. Ours, 16e94b0 -> 42232eb: `car` 6.05 -> 5.49 m (max 188 -> 84
m; smoothed 4.73 -> 5.03 m), unseen vehicles 6.90 -> 5.98 m, `car-quick` (no table below) 6.7 ->
6.0 m, one training drive on `car-one` 14.8 -> 11.6 m and on `car-quick` 19.9 -> 13.7 m, the
untuned sweep at N = 10..160 35.2 / 23.0 / 14.7 / 11.8 / 9.6 -> 21 / 15 / 10 / 10 / 8 m, `car-one`
10.7 -> 6.5 m (echo off 9.8 -> 5.4 m); but the scooter 14.83 -> 14.97 m (before the speed exponent
14.0 m: its validation drives 16.8 -> 18.0 m), the folder of own drives 9.3 -> 12.3 m and `car` on
true labels 6.05 -> 6.58 m (max 517 m: one transient). The ±2σ bands stay too wide: `car` 98.1 %,
unseen 98.9 %, scooter 99.3 %. A fixed lag of one or two windows is worse than the filter (5.9
and 5.8 m against 5.5 m on `car`; at 16e94b0 6.2 and 6.0 m against 6.05 m), which a smoother of a
right model should not be on average: the tempered evidence is not the model's likelihood; not
understood further.

Session 22 (commits 92c267b, 045cd4f, 16e94b0; every table below made at 16e94b0 but the CNN's,
the levelling's and the hostile run's). The front end levels with the gravity of its warm-up's
straights (the first 60 s), where a drive that set off from rest was accelerating on average:
on 16 `car-quick` drives that gravity lay 0.16-0.59 m/s² forward of their stops', and the speed of
their first 40 s was 0.66-0.99 of the truth. The warm-up's samples now go once through a dead
reckoning of their own first; where it began at rest, the bias it learned is the prior mean of
the one that runs (`fusion.frontend.WARMUP_BIAS_PASS`): 1.00-1.04 on 13 of them (3 were not seen
at rest before moving). The start's speed prior sits about the training drives' moving speed at
the route's start, not alike up to a cap, and the untuned emission power is 0.5 (the tuned runs
chose 0.1-0.7). Ours, c6d4fd9 -> 16e94b0: `car` 6.01 -> 6.05 m (its along-route dead reckoning
41.3 -> 24.5 m), unseen vehicles 8.27 -> 6.90 m (58.8 -> 43.0 m), the scooter 15.72 -> 14.83 m
(smoothed 10.43 -> 11.30 m), `car-quick` (`python -m fusion.pipeline --scenario car-quick`, no
table below) 9.5 -> 6.7 m (39.5 -> 24.4 m), one training drive on `car-one` 16.9 -> 14.8 m and on
`car-quick` 19.7 -> 19.9 m; the five real exports start moving, and their dead reckoning is the
same to the digit. The posterior's ±2σ bands widened against the smaller errors: `car` 97.9 ->
98.3 %, unseen 98.3 -> 98.9 %, scooter 93.8 -> 99.8 % (its 5-95 % quantiles 84 -> 90 %),
`car-quick` 98.4 -> 100 %.

Since commit 864cc56 the joint filter hears the segmentor only in the states that move (none
at a standstill, all of it from `JointFilterConfig.still_speed_mps`, 3 m/s, up; `tune` tries 0,
1.5 and 3), and since f86a372 `fit` trains the segmentor on moving windows only: a standing car
shakes with its engine wherever it stands, and a segmentor trained on drives that start standing
called long stops "segment 0". Ours, before -> after, same drives: `car` 7.8 -> 7.0 m (max 103 ->
71 m), unseen vehicles 9.8 -> 8.9 m (max 910 -> 248 m), `car-quick` 46.5 -> 9.6 m, the folder of
own drives 49.1 -> 10.7 m, but the scooter 23.0 -> 29.4 m (its validation drives chose 3 m/s:
39.7 m against 52.7 m at 0; on its test drives 0 would give 25.8 m). The segment-level HMM,
which hears every window, lost on `car` (57.0 -> 78.4 m) and on unseen vehicles (59.5 -> 123.5 m):
the segmentor no longer knows standing windows (a scooter trained on every window, as before,
gives ours 30.0 m, so the scooter's loss is the rule's). Hearing it only
while moving by the dead-reckoned speed was tried on `car-quick` (HMM 50.3 -> 52.9 m) and not kept.

Since commit 24c8c14 the dead reckoning reads a turn's speed (lateral force over yaw rate) only
where the lateral force is at least 0.3 m/s² (`SpeedFilter.NHC_MIN_LAT_MPS2`, the road's
crossfall): a phone on a scooter's handlebar turns with the steering, and its wobble, at no
lateral force, set a speed not yet known to zero. The scooter's along-route dead reckoning 121 ->
73 m, ours 29.4 -> 28.0 m; `car-quick` ours 9.6 -> 9.5 m (`python -m fusion.pipeline --scenario
car-quick`, commit c1688f4; no table below); the real exports' batch dead reckoning
within 0.1 m/s of before. The real-dr tables gain the front end's rows: the speed that `locate`
runs, its mounting from the first 60 s of samples, and since commit 4790331 its yaw estimated
again every 30 s from all samples since (`fusion.frontend.REFINE_S`): speed RMS error on the five
exports 3.6 / 2.3 / 9.5 / 6.7 / 2.2 -> 3.1 / 1.5 / 9.6 / 6.7 / 2.2 m/s. On rsq_q3-01 (108 s) and
rsq_q2-01 it still covers only 0.37 and 0.85 of the GNSS distance, where the batch dead reckoning,
with the whole recording's mounting, covers 1.06 and 0.91: the first 70 s give a yaw 19° off on
rsq_q3-01 (124.5° against 105.8°), and on rsq_q2-01 no turn shows the forward sign for 100 s.

Since commit b03ecd5 the speed filter reads the mounting's own yaw sd (`MountingEstimate.yaw_sd_rad`,
the principal axis' sampling sd or the turns' spread): a yaw off by e reads e a_lat of a turn's
lateral force as forward force, so in turns the speed's prediction is less certain by
`SpeedFilter.YAW_SD_GAIN` = 3 times that sd. The front end's speed RMS error on the five real
exports 3.1 / 1.5 / 9.6 / 6.7 / 2.2 -> 3.0 / 1.2 / 9.2 / 5.4 / 2.2 m/s, RMS(error / sigma) 1.31 /
0.27 / 1.37 / 1.28 / 1.55 -> 0.83 / 0.22 / 1.27 / 0.61 / 1.37; the simulated mountings are good to
the 1° floor, and `car` ours stays 6.9 m. Since commit e692f3f a sign test on turns too gentle
for the turn regression gives the forward sign where neither it nor a start does: rsq_q2-01, which
sets off rolling, had no speed for its first 160 s (its warm-up guessed the wrong sign); its front
end's speed RMS error 9.2 -> 5.3 m/s, RMS(error / sigma) 1.27 -> 1.04. rsq_q3-01 is signed at 60 s
instead of 70 s, with a mounting as far off as before: 5.4 -> 6.2 m/s. Since commits 0affafa and 349d030 a vehicle that leans
into its turns (`strapdown/lean.py`: the scooter, the phone on its handlebar) has its turn speed
read from the level lateral force; its turn readings had been a median 0.45 of the true speed.
The scooter's along-route dead reckoning 73.2 -> 42.1 m, its validation drives' error (what `tune`
chooses on) 41.6 -> 17.2 m, but ours on its test drives 28.0 -> 33.7 m: the settings chosen on the
validation drives trust the dead reckoning most and drop the pull to the speed profile, and two
test drives' dead reckoning is poor (0.58 and 1.37 of their distance). No car drive, simulated or
real, is judged to lean. Since commit 1662a70 the stillness detector sees the scooter's stops
through its rider's sway: where a recording's quietest windows are quiet in acceleration but not
in rotation (the handlebar turns 0.01-0.06 rad/s while the scooter stands), it reads the angular
rate high-passed at 5 Hz. 31 of the scooter's 63 drives had had no zero-velocity update at all;
its along-route dead reckoning 42.1 -> 28.4 m, ours 33.7 -> 16.7 m, ±2σ 81 -> 94 % (no car,
simulated or real, switches).

Road-profile realism: since SIM_VERSION 9 (transverse cracks and spalls on city asphalt) two
drives of one vehicle correlate within 0.1 of the held-out real pair at 1, 5, 10 and 20 m (the
envelope table below). The two rates were set against that one real pair, so the match is a
calibration, not a validation. Pairs of two vehicles are within 0.1 at 5, 10 and 20 m and 0.11
above it at 1 m. (The table took the first six drives of `car` before commit 6c370fe: ten
same-vehicle pairs and five pairs with one other car, which gave 0.12-0.16 above the real pair
at 1-5 m; it now takes two drives from each of five cars.) Tables made before SIM_VERSION 9 (their provenance line says so) come from drives more
alike at 1-5 m (0.52 / 0.59 at SIM_VERSION 7, 0.67 / 0.72 before) and are to be run again.

Timings drift on this machine more than most code changes move them, so `python -m fusion.benchmark
filter-speed` times each figure five times in a row and reports the median and the range (since
commit f710d71). Two runs each of the code of f710d71 and of e692f3f, in turn, gave the joint step
0.36-0.42 against 0.40-0.43 ms (car route) and 5.4-5.7 against 4.4-4.7 ms (10^4 cells), the
road-profile update 0.58-0.62 against 1.10-1.14 ms (prior over 600 m), `locate` 753-813x against
573-585x real time. Alternated within one process, best of eight rounds, the 10^4-cell step took
6.0 against 7.0 ms. Between the two commits the numbers are the same (tracks within 2e-12 m): the
speed filter in plain floats, the road-profile query sorted once per window and the map's stretches
computed once per drive, the pull's bins found before the mass moves, the speed step's product on
one BLAS thread where it is small.

Since commit 61f0fca `tune` also chooses the joint filter's cells, 10 or 5 m
(`fusion.tuning.CELL_SIZES`). A grid filter's shift splits each speed bin's mass between
the two nearest cells; that adds up to a quarter of a cell squared of variance per window which
the motion model does not have (numerical diffusion; `tests/test_joint_filter.py` checks the
binomial spread). The car's validation drives choose 5 m (7.5 -> 7.0 m), the unseen cars' too
(6.6 -> 6.0 m), the scooter keeps its 8 m cells (21.3 against 22.3 m): its dead-reckoned distance
is off by a per-drive scale its model lacks, and the spread covered for it. Since commit c1eef09
the relocation is 1e-6 per window by default and `tune` tries 1e-5, 1e-6 and 1e-7 (every
validation table had 1e-6 best, 1e-4 worst; with 5 m cells the unseen cars' tie kept 1e-5 and
their test drives lost their way: mean 11.1 m, largest error 1.1 km). Since commit a9f4d2e the
off-route layer's cells are about 40 m whatever the route's cells (8 of 5 m): with 4 of 5 m, the
car's six detours came back in 23-43 windows instead of 20-32 and the smoothed on-route chance's
ROC area fell from 0.98 to 0.92 (recovery table below: now 20-31 windows, 0.99). Ours, d999a82 ->
a9f4d2e: `car` 6.9 -> 6.3 m (p95 23.6 -> 20.8 m, max 82 -> 118 m, ±2σ 98.5 -> 97.5 %, 5-95 % 96.3 ->
94.0 %; at c1eef09, with 20 m off-route cells, 6.4 m and max 71 m), unseen cars 9.1 -> 8.6 m (max
380 -> 382 m, ±2σ 99.0 -> 98.7 %; 8.1 m at c1eef09), the scooter the same. A bank of
joint filters over the drive's scale (Magill's multiple-model estimator: five scales, weighed by
their evidence) was tried on the scooter and not kept: the weights followed the speed profile and
the segmentor's speed-dependent weighing rather than the scale (validation drives 17.2 -> 21.6 m).

Since commit f9ea9d3 P's quasi-static test compares a block's norm with gravity's norm in the
quietest blocks (`strapdown.preprocess.gravity_norm`), not with the median of all the blocks'
norms, which is an accelerating one where a drive sets off on its straights: the mean drift of
P's gravity from the stops' gravity on 16 `car-quick` drives went 2.52° -> 0.55° (gravity-drift
table below), and at 10 Hz no remount is found where none happened (2 before). P now says when a
remount may have begun and when the phone surely lay in its new attitude (`settled_s`), and the
front end warms up the new mounting from the second (it had mixed two gravities when fewer
blocks passed the test). Since commits ac56315 and 5a15a29 the speed filter weighs each stop
against a crawl (a Gaussian sum of "stopped" and "creeping", `SpeedFilter.STOP_PRIOR`): the
simulated car's drive d014 creeps at 2-4 m/s in a queue, its quiet windows were taken for stops,
and its speed sat at 0 with a 2 cm/s sigma, 186 sigmas off. The front end's RMS(error / σ) on the
`car` test drives 4.41 -> 0.55 (d014 13.17 -> 0.63), its RMS error 0.72 -> 0.72 m/s. Ours,
a9f4d2e (or 42ada5c, 2222b2b) -> 5a15a29, both changes together: `car` 6.32 -> 6.12 m (max 118 ->
186 m; the segment HMM 83.5 -> 70.2 m), unseen cars 8.64 -> 8.52 m (max 382 -> 283 m), the scooter
16.27 -> 16.18 m (smoothed 12.4 -> 11.0 m), the folder of own drives 10.8 -> 11.6 m, `car-quick`
11.0 -> 14.4 m (its drive d011 17.6 -> 26.8 m; smoothed 8.2 -> 7.8 m); the along-route dead
reckoning, a baseline, 37.8 -> 40.0 m on `car`. The oracle row (exact labels) 8.7 -> 6.6 m. With
the CNN (5a781ed -> eee12c4) 6.1 -> 6.1 m (max 144 -> 368 m, smoothed 5.0 -> 4.9 m).

Since commit a8bcfe2 `fit` reads the axle echo by default where the training drives agree on one
wheelbase (`PositionerConfig(axle_echo='auto')`: their values spread at most 6 cm,
`fusion.speed_scale.ONE_VEHICLE_SD_M`). On the five real exports (real-dr table, the row
`native, front end, axle echo`: the speed `locate` runs, each export's wheelbase from the other
four) the front end's speed RMS error against GNSS is 2.1 / 1.1 / 2.4 / 1.1 / 1.6 m/s with the
echo against 3.0 / 1.2 / 5.3 / 6.2 / 2.2 without, 0.98-1.07 of the distance against 0.44-1.05.
Since commit 12dc257 a speed sd of 5-10 m/s no longer counts as unknown (`axle_echo.BROAD_SD_MPS`),
which on rsq_q1-00 had read a body resonance at 0.42 s as the echo for a minute (4.0 m/s RMS).
The simulator disagrees: on one car's drives (`car-one`, the two tables of it below) the echo
gives ours 11.1 m against 10.4 m without at 2681f4e (max 1180 against 356 m; 11.2 and 10.5 m at 5626274), the front end's speed 1.04
against 0.84 m/s RMS. Three of its four test drives read 0.44-0.49 m/s with the echo against
0.68-0.78 without; on the fourth, d017, a reading at the start (the speed unknown, the car setting
off) and the 4 s windows across decelerations, whose autocorrelation the faster and louder part
dominates, read 12 m/s where the car slowed to 5, and the echo then held the speed there (1.90
against 1.11 m/s). Gating the echo by a steady speed over its window (tried: the speed within 10,
15 or 20 % of itself) made the real exports worse (rsq_q1-00 2.1 -> 3.4-3.9 m/s), so it was not
kept. On the simulated campaigns of several cars (`car`, unseen vehicles, `car-quick`) and on the
scooter `auto` reads no echo, and their figures are as before.

Since commit 55ce7ff the joint filter keeps its beliefs speed-major (the position shift and the
weighing run over contiguous rows) and pulls the speed to the route's profile as a contraction by
``1 - g``, folded into the speed step's matrix, then a translation by ``g v_profile`` per cell
(before: one split of the pulled speed per cell and bin, scattered); translation, shift, switch
and relocation are one pass. The filter-speed benchmark run back to back before and after (AMD
EPYC, one core, a slow hour for this machine): 0.57 -> 0.47 ms per window with 600 cells, 0.92 ->
0.70 ms with 1200, 7.71 -> 5.20 ms with 10^4, `locate` 442x -> 490x real time; the two filters'
steps interleaved window by window in one process, at da13899, took 0.81-0.84, 0.80-0.85 and
0.68-0.88 of the old one's time in three runs (the table below is one run in a noisy hour). The two splits add
up to half a speed bin² of variance per window where one added a quarter; ours on `car` 6.12 ->
5.95 m (max 186 -> 61.5 m; its validation drives now choose a relocation of 1e-7 instead of 1e-6,
±2σ 97.8 -> 97.6 %), on unseen vehicles 8.52 -> 8.61 m (max 283 -> 330 m, ±2σ 98.7 -> 98.8 %); the
scooter's validation drives choose no pull, and its figures are as before.

Since commit ad4a92e (4561a8f as reviewed) a drive begins where the training drives began: each
one's first labelled window, spread by 5 m or a cell (GNSS at a standstill), a mixture over the
drives with the route's first 20 m alike weighed as one more drive, instead of the first 20 m
alike; and the filter's first step is half a window long (the recording begins there), not a
stride. Standing at the start, the simulated cars had been placed 10-15 m ahead for their first
10-15 windows. Ours, 8e36a1c -> 4561a8f: `car` 5.95 -> 5.72 m (p95 19.7 -> 18.8 m, smoothed 5.02
-> 4.84 m, 5-95 % quantiles 94.5 -> 95.5 %), unseen vehicles 8.61 -> 8.34 m, the scooter 16.18 ->
15.74 m (smoothed 11.0 -> 10.4 m). One car's drives (`car-one`, two validation drives to tune
on) lost a little over both changes, 2681f4e -> 5626274: with the echo 11.05 -> 11.23 m (max 1180
-> 1267 m), without it 10.37 -> 10.46 m. Since commit e1b67fb each drive's spread is 5 m whatever
the cell, and what lies before the route's first cell is that cell's (it had been spread over the
cells ahead: standing simulated scooters, on 8 m cells, were placed 9 m ahead at their first
window); 4561a8f -> 1317828 (the other change there, the road-profile matcher's scales in one
matrix product, leaves its likelihoods as they were to 1e-15): `car` 5.72 -> 5.70 m (smoothed
4.84 -> 4.82 m), unseen vehicles 8.34 -> 8.32 m, the scooter 15.74 -> 15.60 m (smoothed 10.44 ->
10.14 m); with the saved models, the first 10 windows of the test drives 7.7 -> 7.0 m (`car`) and
12.5 -> 10.5 m (scooter).

A model trained on one drive (the held-out real pair is run so: one pass to train, the other
to locate, untuned; `python -m fusion.benchmark one-drive`, below) had no second drive for the
road-profile map's leave-one-out, and took the default null, 0.1 +- 0.12, narrower than the null
of a one-drive map (0.15 +- 0.16, leave-one-out on two `car-one` drives). Chance peaks were then
strong evidence. Since commit 03766ad that null is learned from the drive itself, its stretches
against its own map far from where they were taken, where the drive holds 20 such stretches
or more (on the real Győr exports, each trained alone with `python -m fusion train EXPORT --out
M`, the model's `r_off` is 0.18 +- 0.17, 0.19 +- 0.15, 0.15 +- 0.15 and 0.16 +- 0.15 for rsq_q1-00,
q2-00, q2-01 and test-00, each with a higher mean and a wider sd than the old default; rsq_q3-01,
950 m, has too few stretches and takes the new default, 0.15 +- 0.16; one-drive models saved
before keep their old null until trained again): on `car-one`, trained on each of three drives
in turn, ours 35.1 / 26.9 / 19.7 -> 22.4 / 16.5 / 15.6 m (mean 27.2 -> 18.2 m, smoothed 28.0 ->
14.9 m; the same benchmark run on commit 1317828's library for the first figures). Tempering the
segmentor more (emission power 0.35 for 1.0, what `tune` picks on `car`) gave 15.1 / 13.0 / 14.2 m
there, but it cost the untuned sweep on `car-quick`'s 12 training drives 15-25 % (N = 10..160:
22.4 / 17.7 / 10.9 / 8.7 / 7.9 -> 24.8 / 20.3 / 13.6 / 11.3 / 9.8 m; both with `HMMConfig`'s
default set to 0.35 for the run). So the default stays 1.0: the best tempering depends on how
many drives trained the segmentor. On `car-quick`'s 1.5 km (the second one-drive table, closer
to the real pair's 1.28 km) a drive holds fewer than 20 stretches far enough apart, and the new
default null serves: ours 36.6 / 20.5 / 50.3 -> 43.1 / 13.9 / 35.9 m (mean 35.8 -> 30.9 m, ±2σ
80-90 % -> 83-96 %), but smoothed 15.0 -> 17.5 m.

Four changes of session 21 came from following that `car-quick` table drive by drive (the
figures of each commit's message and docstring; every table here at c6d4fd9). The axle echo's
broad search (speed unknown) is no longer made over a window in which the car may have stood
(commit 7df68c7): drive d000 stood 3 s at its start, too short for a stop to be seen, and the
echo took its idling engine's tone for a speed (14 m/s at 1 m/s); its speed RMS error 4.04 ->
0.66 m/s, the five real exports' dead reckoning the same to the last digit. The dead-reckoning
scale `fit` learns is shrunk towards 1 by as much as the drives leave it uncertain (a3ce5be,
ac8a3bd): one 1.5 km drive's 0.943 had gone to every later drive. A route from one drive's GNSS
bridges a gap in the fixes by the smoother's motion, not a chord (587982f, ac8a3bd): d004 lost
its fixes for 14 s at a corner, and the chord cut it by 37 m (9 m now). The segmentor's
emission floor is 0.2 of the uniform instead of 0.05, and `tune` also tries 0.05 (d153842):
untuned models, one window weighs a segment at most 30 times another instead of 120. One-drive,
untuned (the tables below, against 2bbb13b and 4696296): `car-one` ours 22.4 / 16.5 / 15.6 ->
22.2 / 13.9 / 14.7 m (mean 18.2 -> 16.9 m, smoothed 14.9 -> 13.7 m), `car-quick` 43.1 / 13.9 /
35.9 -> 17.2 / 14.0 / 28.0 m (mean 30.9 -> 19.7 m, smoothed 17.5 -> 13.2 m; d004's ±2σ 83 -> 79
%); the untuned sweep on `car-quick`'s 12 drives, N = 10..160, 22.4 / 17.7 / 10.9 / 8.7 / 7.9 ->
21.2 / 14.0 / 9.3 / 9.3 / 7.7 m. Tuned on validation drives, where most of this was already
taken care of, the figures barely move or lose a little, 1317828 -> c6d4fd9: `car` 5.70 -> 6.01 m
(max 62 -> 179 m, smoothed 4.82 -> 4.83 m; its validation drives chose the floor 0.2, 6.34 m
against 6.76 m), unseen vehicles 8.32 -> 8.27 m (smoothed 6.7 -> 7.3 m, max 465 m), the scooter
15.60 -> 15.72 m (smoothed 10.14 -> 10.43 m); `car-one`, against 5626274, with the echo 11.2 ->
10.6 m and without 10.5 -> 10.0 m.

Known problem: the joint filter's posterior is not calibrated everywhere (session 24: `car` 98.0 %,
unseen vehicles 98.8 %, scooter 97.5 %, `car-quick` 95.2 %; what follows is from before it). On `car` the truth lies
within its ±2σ 98.3 % of the windows (goal 95 ± 3 %; 97.9 % at c6d4fd9, 97.6 % at 1317828, 97.8 % at 659b801, 98.5 % with 10 m cells,
99.2 % before the standstill rule), on unseen vehicles 98.9 % (98.3 % at c6d4fd9, 98.8 % at 1317828, 98.7 % at 5a15a29, 99.0 % with 10 m cells, 100 % before
the rule); on the scooter 99.8 % (93.8 % at c6d4fd9, before the warm-up's bias made its errors smaller; 93.6 % at 1317828, 94 % at 42ada5c; 81 % before its stops were seen, 87 % before the
lean correction, 95.7 % before the standstill rule). A look on the validation drives of `car` with
the saved model of commit e692f3f: ±2σ 99.7 % as tuned; a speed random walk of 0.7 or 0.5 m/s² instead
of 1, or a speed floor of 0.5 m/s, 99.6-99.7 %; 5 m cells 99.4 % (mean error 6.4 -> 5.8 m, at twice
the step's cost). On five of those drives RMS(error / sd) is 0.54 and the median sd 11.3 m against
a median |error| of 4.2 m: the posterior is about twice as wide as its errors. The evidence is
tempered (the segmentor's power 0.35, the road-profile gain 3), and that is what keeps it from
locking on: at a gain of 5 the validation drives' mean error is 9.3 m and its worst 518 m. Before the rule, on `car`, the median |error| / sd was 0.29
(0.67 for a calibrated Gaussian), and read from the on-route layer alone it was 98.8 %, so the
off-route layer is not the cause; finer cells (5 m) narrowed it a little (5-95 % quantiles 96.5
-> 93.5 % on SIM_VERSION 7); no motion or evidence setting tried narrowed it further. What is
under-credited is the road-profile match: on `car`'s validation drives (the models of commit
0ea1711) it cuts the mean error from 15.1 to 6.4 m but the median sd only from 22.6 to 11.8 m; its
correlation falls by half only some 25 m either side of the true place, since a road's roughness
changes in patches tens of metres long. Matching without that slow part (the map and each stretch
less a running mean of 20 or 40 m) sharpens the peak to a few metres but lowers its contrast: `car`
ours 8.6 and 8.4 m against 7.0 m, so not kept. The front end's speed sigma is twice too wide on
the simulated car (below: RMS(error / σ) 0.46-0.66 per drive since the crawl's fix); the joint filter fed that sigma times 0.35 with a 0.3 m/s floor covers
98.6 % (96.5 % with 5 m cells) at a mean error of 7.1 m (6.4 m) instead of 6.4 m: the simulated
car's dead reckoning is easier than a real phone's (0.7 m/s RMS against 1.2-6.2 m/s), a gap in
the simulator rather than in the filter.
"""


def _prov(d: dict, command: str) -> str:
    m = d.get("machine", {})
    cmd = d.get("command") or command
    return (f"Command: `{cmd}`  \nMachine: {m.get('cpu', '?')}, {m.get('cores', '?')} cores, Python "
            f"{m.get('python', '?')}; {m.get('date', 'date not recorded')}, commit {m.get('commit') or '?'}, "
            f"simulator {'SIM_VERSION ' + m['sim_version'] if m.get('sim_version') else 'version not recorded (before SIM_VERSION 7)'}\n")


def _summary_table(summary: dict) -> str:
    lines = ["| estimator | acc | 2-acc | mean m | median m | p95 m | max m |", "|---|---|---|---|---|---|---|"]
    for r in summary.values():
        acc = f"{r['acc']:.2f}" if "acc" in r else "-"
        acc2 = f"{r['acc2']:.2f}" if "acc2" in r else "-"
        lines.append(f"| {r['label']} | {acc} | {acc2} | {r['mean_m']:.1f} | {r['median_m']:.1f} | "
                     f"{r['p95_m']:.1f} | {r['max_m']:.1f} |")
    if "within_2sd" in summary.get("fused", {}):
        lines.append(f"\nThe joint filter's posterior lies within ±2σ of the reference "
                     f"{100 * summary['fused']['within_2sd']:.0f} % of the windows (its own sd, nothing added)"
                     + (f"; the truth lies between its 5 % and 95 % quantiles {100 * summary['fused']['within_q90']:.0f} % "
                        f"of the windows (90 % if the posterior's shape is right, whatever its tails)."
                        if "within_q90" in summary["fused"] else "."))
    return "\n".join(lines)


def _positioning(d: dict) -> str:
    out = []
    if "title" in d:
        out.append(d["title"] + "\n")
    else:
        out.append(f"{d.get('scenario')}: route {d.get('route_length_m', 0):.0f} m "
                   f"({'true' if d.get('labels') == 'truth' else 'from GNSS'}; true {d.get('true_route_length_m', 0):.0f} m), "
                   f"{d.get('n_segments')} segments, segmentor {d.get('segmentor')}, labels from {d.get('labels')}"
                   + (f", IMU low-passed at {d['lowpass_hz']:g} Hz" if d.get("lowpass_hz") else "")
                   + (f", IMU resampled to {d['resample_hz']:g} Hz" if d.get("resample_hz") else "") + ".\n")
    out.append(_summary_table(d["summary"]))
    sp = d.get("front_end_speed") or {}
    if sp:
        from ..evaluate import format_front_end_speed

        out.append("\n" + format_front_end_speed(sp))
    if (d.get("axle_echo") or {}).get("sentence"):
        out.append("\n" + d["axle_echo"]["sentence"])
    t = d.get("tuning") or {}
    if t:
        from ..tuning import tuning_line

        out.append(f"\nTuned on the validation drives: {tuning_line(t, with_error=False)}.")
    if d.get("timings"):
        out.append("Timings (s): " + ", ".join(f"{k} {v:.0f}" for k, v in d["timings"].items()) + ".")
    return "\n".join(out)


def _gnss(d: dict) -> str:
    from .gnss_labels import speed_steps_line

    r = d["results"]
    lines = [f"True route {r['true_length_m']:.1f} m; labels of the {r['n_train']} training drives at 1 s steps "
             f"within 5 s of a fix.\n", "| reference drives | route length m | error % | label error median m | p95 m |",
             "|---|---|---|---|---|"]
    for k, v in r["routes"].items():
        lines.append(f"| {k} | {v['length_m']:.1f} | {v['length_error_pct']:+.2f} | {v['label_error_median_m']:.2f} | "
                     f"{v['label_error_p95_m']:.2f} |")
    if "real_second_difference_median_mps2" in r:
        lines.append(f"\nGNSS second difference of 1 Hz positions (median): simulated "
                     f"{r['sim_second_difference_mps2']:.2f} m/s², real {r['real_second_difference_median_mps2']:.2f} "
                     f"m/s² (" + ", ".join(f"{k} {v:.2f}" for k, v in r["real_second_difference_mps2"].items()) + ").")
    steps = speed_steps_line(r)
    if steps:
        lines.append(f"\n{steps}.")
    return "\n".join(lines)


def _real_dr(d: dict) -> str:
    from .real_dr import format_table, format_variants

    r = d["results"]
    return format_table(r["native"]) + "\n\n" + format_variants(r["variants"])


def _hostile(d: dict) -> str:
    from .hostile import format_table

    return "```\n" + format_table(d["results"]) + "\n```"


def render(root: Path) -> str:
    from ..sim.campaign import SIM_VERSION

    parts = [INTRO.format(sim=SIM_VERSION)]
    for title, rel, command, kind in RUNS:
        parts.append(f"## {title}\n\n*{kind}*\n")
        path = root / rel
        if not path.is_file():
            parts.append(f"Not run in this checkout: `{command}` writes it.\n")
            continue
        d = json.loads(path.read_text(encoding="utf-8"))
        if rel.endswith("gnss-labels-car.json"):
            body = _gnss(d)
        elif rel.endswith("real-dr.json"):
            body = _real_dr(d)
        elif rel.endswith("hostile-real.json"):
            body = _hostile(d)
        elif rel.endswith("recovery-car.json"):
            from .recovery import format_table as recovery_table

            body = recovery_table(d["results"])
        elif "one-drive" in rel:
            from .one_drive import format_table as one_drive_table

            body = one_drive_table(d["results"])
        elif "delay" in rel:
            from .delay import format_table as delay_table

            body = delay_table(d["results"])
        elif rel.endswith("filter-speed.json"):
            from .filter_speed import format_table as speed_table

            body = speed_table(d["results"])
        elif rel.endswith("strapdown.json"):
            from .strapdown_speed import format_table as strapdown_table

            body = "```\n" + strapdown_table(d["results"]) + "\n```"
        elif "gravity-drift" in rel:
            from .gravity_drift import format_table as drift_table

            body = drift_table(d["results"])
        elif rel.endswith("envelope-car.json"):
            from .envelope_realism import format_table as env_table

            body = env_table(d["results"])
        elif "sweep" in rel:
            from .sweep import format_table as sweep_table

            body = sweep_table(d["results"]) + "\n\n![error against N](figures/sweep.png)"
        else:
            body = _positioning(d)
            if rel == "runs/car-forest/report.json":
                body += ("\n\n![error CDF on the car test drives](figures/car_error_cdf.png)"
                         "\n\n![the car route's vibration map](figures/car_vibration_map.png)")
        parts.append(body + "\n\n" + _prov(d, command))
    return "\n".join(parts)


#: files copied beside docs/RESULTS.md, so that the committed document shows its sources
_COPIES = {"runs/car-forest/error_cdf.png": "figures/car_error_cdf.png", "runs/sweep.png": "figures/sweep.png",
           "runs/car-forest/vibration_map.png": "figures/car_vibration_map.png"}


def main(root: Path, out: Path) -> Path:
    import shutil

    out.write_text(render(root), encoding="utf-8")
    for src, dst in _COPIES.items():
        if (root / src).is_file():
            (out.parent / dst).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(root / src, out.parent / dst)
    runs = out.parent / "results-json"
    for _, rel, _, _ in RUNS:
        if (root / rel).is_file():
            dst = runs / rel.replace("runs/", "").replace("/", "__")
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(root / rel, dst)
    return out
