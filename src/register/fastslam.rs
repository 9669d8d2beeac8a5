//! FastSLAM with line landmarks, as in the IST Lisbon landmark paper (*Discussion of
//! the application of several landmark extraction and matching algorithms*), with a
//! FastSLAM 2.0 proposal (Montemerlo et al., "FastSLAM 2.0", 2003) that matches the
//! scan's points to each particle's landmarks first, by default.
//!
//! Each particle carries a pose and a map of line landmarks `(r, alpha)` in the world
//! frame, each with its own 2x2 EKF and the extent seen of it. Per scan that has moved
//! `update_m` (0.2 m) or turned `update_deg` (5 degrees) by the odometry since the last
//! one that updated (the scans between follow the odometry from the particles' poses,
//! as in gmapping's `linearUpdate` and `angularUpdate`):
//! 1. **Motion**: the logged odometry increment since that scan, with Gaussian noise of
//!    `motion_share` (5 %) of its length and rotation plus `motion_floor_m` (1 cm) and
//!    `motion_floor_deg` (0.5 degrees); with `motion: icp`, ICP's increment (below).
//! 2. **Lines**: the scan's lines from a per-scan extractor ([`crate::scan_lines`]:
//!    `ransac` or `hough`, clustered), each with its `(r, alpha)` covariance (floored at
//!    `sigma_r_m`, `sigma_alpha_deg`) and end points.
//! 3. **Association**, per particle and observed line: the predicted observation of a
//!    landmark is `alpha_s = alpha - theta`, `r_s = r - (x cos alpha + y sin alpha)`
//!    (flipped to `r_s >= 0`); with innovation covariance `S = H P H^T + R` (FastSLAM
//!    2.0 adds the pose's `Hx Sigma Hx^T`). *Mahalanobis* (the default): the landmark of
//!    smallest Mahalanobis distance, if below the chi-square gate (9.21, 99 %); *NN*
//!    (the paper's): the landmark nearest by the distance of the particle's projections
//!    onto its line and onto the observed line, if within `nn_max_m` (0.5 m); *ML*: the
//!    landmark of largest likelihood, if above `new_likelihood` (the paper's p0).
//!    Otherwise the line is a new landmark, its covariance the observation's carried
//!    into the world frame by the Jacobian of the inverse measurement model (times 4).
//!    Only landmarks whose extent, widened by `extent_margin_m` (1 m), overlaps the
//!    observed segment are candidates (with `one_sided`, only those seen from the side
//!    the line is seen from), and only where the innovation is within 1 m and 0.5 rad.
//! 4. **Update**: the matched landmark's EKF (its extent grows to cover the segment), and
//!    the particle's weight times the likelihood of each match (a new landmark
//!    contributes p0), raised to `weight_exponent` (0.1).
//! 5. **Resampling** (low variance, seeded) when the effective sample size falls below
//!    half the particles.
//! 6. **Polish**, after the last scan: every scan's pose refitted to the chosen
//!    particle's final landmarks (`polish`, *Polish* below).
//!
//! With `proposal: odometry` (FastSLAM 1.0, as in the paper) step 1 draws each particle's
//! pose from the motion model and steps 3-4 follow. With `proposal: lines` (FastSLAM 2.0)
//! step 1 gives a Gaussian over the pose instead; the matched lines update it in turn (an
//! EKF on the pose), each line's likelihood taken under the pose's covariance before its
//! own update (so the weight is the likelihood of all the lines given the motion alone);
//! the pose is drawn from the result and the landmarks are updated from it. With
//! `proposal: scan` (the default) the Gaussian of step 1 is first updated by the scan's
//! points (`match_points`): about 120 of its returns are fitted to the particle's own
//! landmark segments by point-to-line Gauss-Newton under that Gaussian as a prior
//! (pairs within `scan_coarse_m`, 1 m, for three iterations, then `scan_fine_m`, 0.3 m;
//! a Huber kernel of 5 cm; each point worth `scan_point_weight`, 0.1, of a measurement
//! of sigma `sigma_r_m`, as neighbouring beams of one wall are not independent; a
//! landmark pairs only with points seen from a side it has been seen from); the optimum
//! and its inverse Hessian are the prior of the lines' step, and the points' misfit
//! (squared distances capped at 0.3 m, a point with no landmark counted at the cap)
//! enters the log weight with the share `scan_weight`, 0.1, tempered as the lines'.
//!
//! With `motion: icp` (the paper's fifth model, which it runs on ICP instead of
//! odometry; [`crate::register::fastslam_registration`]) the logged poses are first
//! replaced by plain scan-to-map ICP's (no loop closure), and the motion noise is
//! `icp_motion_share` (2 %), `icp_motion_floor_m` (5 mm) and `icp_motion_floor_deg`
//! (0.2 degrees), widened on each axis where ICP's increment and the odometry's differ
//! by more than the odometry's own noise (`icp_disagreement`, *Where ICP and the
//! odometry disagree* below).
//!
//! The trajectory is the path of the particle whose whole path weighs most: every
//! step's increment to its log weight, summed through resampling (*Choosing the path*
//! below).
//!
//! Why these choices (drift seed 1, FastSLAM seeds 1-3, 100 particles, measured
//! 2026-12-17 on the drifted shared logs, ATE in metres, the paper's four models; every
//! figure before the *Tempered weights* bullet with untempered weights, exponent 1, and
//! every figure before the last bullet, *The scan proposal*, with the lines proposal):
//! - *FastSLAM 2.0.* With 1.0 the lines only weigh particles the odometry put in the
//!   right place; 2.0 moves them there. With the extents below, model I (RANSAC + NN)
//!   gave intel 0.23 with 2.0 against 0.54 with 1.0, fr101 0.10 against 0.13 (means);
//!   against the paper's 1.0 with infinite lines, intel 0.61 -> 0.23, fr079 0.22 -> 0.13,
//!   fr101 0.20 -> 0.10. It did not help on aces (1.4 with 2.0, 1.3 with the paper's
//!   1.0) or csail (0.7 with either): their loops come back too far off for the lines
//!   to be matched, and 300 or 1,000 particles did no better.
//! - *Extents.* The paper's landmarks are infinite lines, so a wall matches every
//!   collinear wall of the building. With the 1 m margin, 2.0's csail went from
//!   0.64-2.84 to 0.39-1.25 (model I) and intel's from 0.18-0.29 to 0.21-0.24. Margins
//!   of 0.5 m and 2 m (model II) were no better overall: aces 1.33 and 0.96 against
//!   1.57 at 1 m, csail 0.76 and 1.18 against 0.83.
//! - *One-sided landmarks* (`one_sided`, off by default). The paper's `(r, alpha)` line
//!   has no side, so the two faces of a wall 10-20 cm thick, seen from the rooms on
//!   either side, fall within one landmark's gate and pull the pose by the wall's
//!   thickness. With `one_sided` a landmark records the side it was seen from (whether
//!   its predicted observation is flipped) and matches only lines seen from that side.
//!   Measured 2026-12-17 (FastSLAM seeds 1-3, off -> on): csail improves with three
//!   models of four (I 0.71 -> 0.39, II 0.83 -> 0.51, III 0.93 -> 0.43; IV 0.35 ->
//!   0.48), but the simulated office gets worse with every model (I 0.021 -> 0.031,
//!   III 0.036 -> 0.062: its walls are seen from both sides with no thickness, so each
//!   face has half the observations), and so do intel II and IV (0.28 -> 0.56, 0.62 ->
//!   0.87), fr101 I (0.10 -> 0.12) and aces I (1.39 -> 1.63). The best model per log
//!   got worse on five of the six logs, so it stays off.
//! - *What the logs are like* (measured 2026-12-17 with a per-scan trace, model I, seed
//!   1, not kept in the code). The shared logs keep a scan about every metre: median
//!   steps of 1.05 m and 20 degrees on csail, 0.97 m and 11 degrees on aces, 0.67 m and
//!   22 degrees on intel, 0.99 m and 18 degrees on fr101; 3-5 lines a scan. Consecutive
//!   scans share few lines, so each scan's weights decide much: on csail the effective
//!   sample size fell below 2 (one particle's copies replace the rest) on 13 of 406
//!   scans and below 10 on 49, against 2 of 440 on aces, 5 of 910 on intel and 1 of 292
//!   on fr101. A line that matches in one particle and is new in another changes their
//!   log weights by 8-10 (worked out from the covariances: a match scores +3 to +5 with
//!   sigma 3 cm and 2 degrees, a new landmark ln p0 = -4.6), so particles that disagree
//!   over an association do not survive together. On aces the collapse is rare; its
//!   loops come back metres off instead, and part of the error is there before the
//!   first loop: with tempered weights (model II, seeds 1 / 2: 0.44 / 0.41 m in all)
//!   the ATE over the first fifth of the scans is 0.36 / 0.19 m, where plain ICP's is
//!   0.21 and the odometry's 0.23 (its corridors fix little along them); ICP's pose
//!   graph takes that out at the loop closures, a particle filter only if one
//!   particle's history had it right. A larger p0 narrows the 8-10 gap but trades one
//!   log for another (model I, seeds 1-3, p0 0.01 / 0.3 / 3): csail 0.71 / 1.16 / 1.54,
//!   aces 1.39 / 1.28 / 0.80, fr101 0.10 / 0.18 / 0.13, intel 0.23 / 0.22 / 0.25; kept
//!   at 0.01. So does the motion noise (`motion_share` 0.03 / 0.05 / 0.08, the same
//!   runs): csail 0.89 / 0.71 / 0.68, aces 1.80 / 1.39 / 1.21, fr101 0.11 / 0.10 / 0.17,
//!   intel 0.20 / 0.23 / 0.76; kept at 0.05. Associating every line again from the
//!   corrected pose and updating from the prediction with those matches (an iterated
//!   2.0 step, a prototype) gave csail 1.20, aces 1.38, fr101 0.13, intel 0.23: worse.
//! - *Tempered weights* (`weight_exponent`, 0.1). Each scan's likelihood is raised to
//!   this power before it multiplies the weight, as gmapping's `ogain` divides the
//!   log-likelihood (by 3 there): the paper's weights trust each scan as if its lines
//!   were independent and every association sure, and the particle set collapsed as
//!   above. Model I, FastSLAM seeds 1-6 (the office 1-3), exponent 1 / 0.25 / 0.1 /
//!   0.05 / 0.02: csail 0.95 / 0.60 / 0.30 / 0.37 / 0.44 (0.1: every seed 0.23-0.34),
//!   aces 1.43 / 1.15 / 0.97 / 1.91 / 1.80, fr101 0.16 / 0.12 / 0.14 / 0.20 / 0.24,
//!   intel 0.25 / 0.17 / 0.16 / 0.20 / 0.21, office 0.021 / 0.032 / 0.033 / 0.048 /
//!   0.031. The office, whose odometry is the best and whose walls are clean, is the one
//!   log that loses. Still short of the bound on csail (0.15 m), aces (0.28 m) and fr101.
//! - *Motion noise floors.* Over FastSLAM seeds 1-6 (model I), 0.1 degrees and 5 mm
//!   instead of 0.5 degrees and 1 cm gave aces 1.18 instead of 1.43, csail 0.64 instead
//!   of 0.95, fr101 0.11 instead of 0.16 and intel 0.23 instead of 0.25, but fr079 0.26
//!   (0.11-0.54) instead of 0.13 (0.12-0.15); 0.25 degrees gave fr079 0.38 (0.12-1.00):
//!   fr079's 4,791 small steps need the wider floor, and neither meets the bound on aces
//!   or csail.
//! - *Not kept:* floors on the landmarks' covariance (process noise of 1 or 3 cm per
//!   update, model II: aces and csail worse) and FastSLAM 2.0 on plain ICP's increments
//!   in place of odometry (the paper's fifth model, model II, with the lines proposal;
//!   with the scan proposal it is `motion: icp`, below): with 5 % motion noise it
//!   closed most of intel's loop (1.55 -> 0.18-0.28) but spoilt csail (0.11 ->
//!   0.33-0.88); with 2 % csail 0.21-0.40 and intel 0.54-0.87. Again with tempered
//!   weights (model I, seeds 1-3, means; ICP alone: csail 0.11, aces 1.47, fr101 0.04,
//!   intel 1.55, fr079 0.06): with the default noise (5 %, 1 cm, 0.5 degrees) csail
//!   0.23, aces 2.67, fr101 0.16, intel 0.21; with noise fit for ICP's increments (0.5
//!   %, 2 mm, 0.05 degrees) csail 0.12, fr101 0.06, fr079 0.07, but aces 1.13 and intel
//!   1.18: noise small enough to keep ICP's local accuracy leaves the particles too
//!   close together to close the loops, and noise large enough to close intel's spoils
//!   csail and aces (1 % with 5 mm and 0.1 degrees: between the two).
//! - *The particle set* (lines proposal). The best final particle in hindsight (picked with the reference,
//!   [`final_paths`]; FastSLAM seeds 1-3, means) is at 0.53 on aces (model II, chosen
//!   0.77) and 0.28 on csail (model I, chosen 0.31): no path in the set meets the bound
//!   there. On fr101 it is 0.095 (model I, chosen 0.134): the weights missed a path
//!   that would. The paths still differ on the last 136-440 scans of aces and csail
//!   ([`FastSlamStats::diverse_scans`]), so resampling had not left one history.
//!   Choosing the final path by how crisp its point map is instead of by weight (the
//!   fewest distinct 10 cm cells hit by all returns, which needs no reference; a
//!   script outside the repository, 2026-12-17, seeds 1-3, means; weight -> crisp):
//!   fr101 I 0.134 -> 0.112 (bound 0.103), csail I 0.314 -> 0.287, csail III 0.301 ->
//!   0.306, aces II 0.766 -> 0.756, aces I 0.909 -> 0.905, intel I 0.151 -> 0.149,
//!   office I 0.033 -> 0.033 (5 cm or 20 cm cells: fr101 0.112 / 0.111). It meets no
//!   bound the weights miss, costs a pass over every return per distinct path, and was
//!   not kept.
//! - *Updates after motion only* (`update_m`, `update_deg`; measured 2026-12-17, model
//!   I, seeds 1-3, means, every scan / 0.2 m or 5 degrees / 0.5 m or 15 degrees). A
//!   robot standing still gave every scan the floors' noise and the same lines again,
//!   as if they were new evidence: 200 identical scans from one pose drifted along their
//!   one wall into 6 segments of 36 m (with the update rule: one of 14.9 m, as ICP
//!   gives). Of the shared logs only fr079 keeps scans that close (median step 0.10 m
//!   and 1.9 degrees; 3,343 of its 4,790 steps are below both bounds): fr079 0.127 /
//!   0.121 / 0.142, in 15.0 / 6.8 / 2.1 s a seed; intel 0.151 / 0.162 / 0.162 (3 scans
//!   skipped at 0.2 m); office, fr101, csail and aces unchanged at 0.2 m (their steps
//!   are 0.25 m or a turn of 10 degrees, or about a metre); at 0.5 m aces 0.91 ->
//!   2.38 and fr101 0.13 -> 0.16.
//! - *Per-scan lines.* RANSAC gives 3-5 lines a scan on these logs (intel 3.6, aces
//!   3.2, csail 4.8, fr079 5.1), 75-94 % of them matched to a landmark (the report's
//!   `matched_share`). A looser InlierThreshold (3 or 4 cm) barely adds lines (seed 1:
//!   csail 0.39 -> 0.17 or 0.37, aces 0.98 -> 3.6 or 1.8); shorter lines (6 points,
//!   0.3 m) add 1-2 a scan and made intel, csail and aces worse (0.44, 1.09, 2.09;
//!   fr101 0.11 -> 0.09).
//! - *The scan proposal* (measured 2026-12-17, the README's registration table gives
//!   the final figures). The lines proposal corrects a particle's pose with the 3-5
//!   lines of a scan; its points say more, as in gmapping's improved proposal (Grisetti
//!   et al., "Improved techniques for grid mapping with Rao-Blackwellized particle
//!   filters", 2007), which matches each scan against the particle's own grid map.
//!   Matched against the particle's landmarks instead, the best model per log went
//!   (means over seeds 1-3, lines -> scan) from 0.134 to 0.073 m on fr101, 0.766 to
//!   0.305 on aces, 0.301 to 0.250 on csail and 0.030 to 0.020 on the office, and
//!   from 0.158 to 0.251 on intel (still within its bound of 0.3 m), at 3-5 times the
//!   time. Steps on the way, each measured on the same logs: the points alone, with
//!   no side rule and no share in the weight, made csail worse (model I 0.31 -> 0.56
//!   m) and helped aces (II 0.77 -> 0.39); pairing points only with landmarks seen from
//!   the sensor's side took csail to 0.46 and aces to 0.29 (model I); the points'
//!   misfit in the weight (share 0.1; 1 was worse everywhere: csail 0.73, aces 0.45)
//!   brought csail to 0.24 and fr101 to 0.08 but the office from 0.03 to 0.05-0.09.
//!   The office's walls have no thickness and are seen from both sides, where a line
//!   from the far side matches the near face's landmark while its points, seen from
//!   behind, did not: a particle that had made a second landmark for the far face
//!   (failed the association) scored better. Landmarks matched from both sides
//!   (`both_sides`) now pair with points from both: office 0.020, fr101 0.073. Not
//!   kept (each before `both_sides` but the first): a point with no landmark counted
//!   as no misfit (office 0.023, but aces 0.43-2.06 by model) or as 0.3 of the cap
//!   (aces 0.29-0.58, office 0.096): the points with no landmark are what tells a
//!   particle whose loop has closed from one that has not; another point share in the
//!   proposal (0.03: csail 0.27, aces 0.45, model I; 0.3: csail 0.34, aces 0.82) or in
//!   the weight (0.03 / 0.01: aces III 0.40 / 0.45, fr101 II 0.11 / 0.11); 200 or 300
//!   particles (aces I 0.32 / 0.36, csail 0.27 / 0.33). After `both_sides`: a share
//!   of 0.2 in the weight (aces 0.31-1.43 by model, csail II 0.27); 240 or 60 points a
//!   scan instead of 120 (csail II 0.30 / 0.33; aces I 0.31 / 0.39: its scans have
//!   fewer than 240 returns, so it already uses every one).
//!   A per-particle odometry rotation gain (the particles' gains spread by 2 or 4 %,
//!   for the drift's 2 % gyro bias) did nothing with the lines proposal (csail 0.31 /
//!   0.42, aces 1.59, fr101 0.13) and was not kept.
//! - *Polish* (`polish`, on by default; measured 2026-12-17, drift seed 1, FastSLAM
//!   seeds 1-3, means, model II unless named; the README's registration table gives
//!   the final figures). A particle's poses are draws from each step's proposal, each
//!   fitted to the landmarks as they were at that step; the chosen particle's
//!   landmarks at the end have seen every scan. Refitting every scan's pose to them
//!   (`match_points`, 120 points, pairs within `scan_fine_m`, a prior of 5 cm and 1
//!   degree about the filter's pose) took the office from 0.020 to 0.011 m (models
//!   I-IV 0.019 / 0.011 / 0.014 / 0.012) and its map's per-point error from 1.15 to
//!   0.68 cm (0.65 cm from the true poses: 1.77x -> 1.06x), fr101 from 0.073 to 0.066
//!   m; csail (0.250), aces (0.329) and intel (0.298) moved by 2 mm at most (any model
//!   on fr079, intel, aces and csail by 5 mm at most): their error is in the landmarks
//!   themselves. All 1,000-odd points of a scan, a prior of
//!   10 cm and 2 degrees, or pairs within 0.15 m after three iterations within 0.3 m
//!   changed no figure by more than 2 mm. Not kept: alternating the refit with a
//!   total-least-squares refit of every landmark to the points paired with it (3 / 6
//!   rounds: office 0.009 / 0.008, fr101 0.056 / 0.052, but csail 0.249 / 0.248, aces
//!   0.326 / 0.321, fr079 IV 0.078 -> 0.076, intel III 0.250 -> 0.252: millimetres
//!   where the bound is already met, for another pass over every landmark), and the
//!   proposal's mean as the particle's pose instead of a draw from it (office 0.013,
//!   but csail 0.434, aces 0.541, fr101 0.093: the draws keep the particles apart).
//! - *ICP as odometry with the scan proposal* (`motion: icp`, the paper's fifth model;
//!   ICP without loop closure, model II, seeds 1-3, with the polish): with the motion
//!   noise for odometry (5 %, 1 cm, 0.5 degrees; before the polish) csail 0.267, aces
//!   0.537, intel 0.342; with 2 %, 5 mm and 0.2 degrees (the `icp_motion_*` defaults)
//!   csail 0.139, within its bound of 0.153 where FastSLAM on the odometry is not, but
//!   aces 0.456 and intel 0.339 (with NN, the paper's model V: csail 0.160, aces
//!   0.655, intel 0.220); with 1 %, 5 mm and 0.1 degrees (before the polish) csail
//!   0.129, aces 0.607, intel 0.671. ICP's increments are precise but slide in places
//!   (intel and aces come back metres off with ICP alone), and noise small enough to
//!   keep the precision cannot undo a slide. So it is a setting, not the default.
//! - *Particles with the scan proposal* (aces, model I, with the polish, means over
//!   six seeds: the three-seed means of the tables move by several centimetres with
//!   the seeds). 100 / 250 / 500 / 1,000 particles, seeds 1-6: 0.333 / 0.291 / 0.313 /
//!   0.238 m; seeds 7-12: 100 0.359, 1,000 0.250. So 1,000 particles meet aces' bound
//!   (0.278 m) on the mean over twelve seeds (0.244 against 0.346 m), single seeds
//!   still 0.16-0.37 m, at ten times the time (9 s a run on aces against 0.9 s; the
//!   work grows with the particles, and fr079 takes 11-22 s a run with 100, so 100
//!   stays the default). Not so for every model or log: aces III
//!   0.336 (seeds 1-6), csail I 0.280 and II 0.242 (seeds 1-3); the fifth model (ML)
//!   with 1,000: aces 0.270, intel 0.180, but csail 0.180 (0.138 with 100; over seeds
//!   1-6, 0.177 against 0.135, so not the seeds' noise). Other
//!   settings on aces (model I, seeds 1-6; default 0.333): `motion_share` 0.03 / 0.08
//!   0.326 / 0.450, `weight_exponent` 0.05 / 0.2 0.340 / 0.457, motion floors of 5 mm
//!   and 0.25 degrees 0.355, of 2 cm and 1 degree 0.491, `scan_point_weight` 0.2 with
//!   `scan_weight` 0.05 0.545. (These figures are from before *Choosing the path*.)
//! - *Where ICP and the odometry disagree* (`icp_disagreement`, 1; measured 2026-12-18,
//!   the fifth model with ML, means over seeds 1-3 unless named). ICP's increments are
//!   precise where the scan fixes the pose and slide where it does not (intel and aces
//!   come back metres off with ICP alone); the odometry's drift slowly but do not
//!   slide. Where the two differ on an axis by more than the odometry's own motion
//!   noise (`motion_share`, `motion_floor_*`: 5 % of the step plus 1 cm, 5 % of the
//!   turn plus 0.5 degrees), the excess times the gain is added in quadrature to that
//!   axis's noise, so the particles spread where ICP may have slid and keep ICP's
//!   precision elsewhere. On drifted aces 110 of 439 steps differ so, intel 331 of 909,
//!   csail 46 of 405, fr101 54 of 291 (every scan's step; the odometry was the closer
//!   to the reference in 83, 262, 27 and 40 of them). 100 particles, gain 0 / 1: intel
//!   0.391 -> 0.197 (`disagreement_widening_helps_on_intel`), aces 0.457 -> 0.356,
//!   csail 0.138 -> 0.133 (these two before *Choosing the path*); 1,000 particles,
//!   seeds 1-6: aces 0.265 -> 0.251, csail 0.170 -> 0.148. Other gains (100 particles,
//!   before *Choosing the path*, aces / csail / intel): 0.5 0.464 /
//!   0.153 / 0.193, 2 0.481 / 0.208 / 0.229; a dead zone of twice the odometry's noise
//!   0.424 / 0.153 / 0.196, of half 0.347 / 0.173 / 0.186; no dead zone (the whole
//!   difference), gain 0.5: 0.238 / 0.215 / 0.185, and the heading alone 0.281 / 0.187
//!   / 0.194, the translation alone 0.477 / 0.158 / 0.339. Not kept (seeds 1-6): a
//!   mixture, where half the particles draw the odometry's increment at the steps that
//!   differ instead of the widening (100 particles: aces 0.222, intel 0.168, but csail
//!   0.219; 1,000: aces 0.158, csail 0.187; with the widening too 0.126 / 0.242; a fifth
//!   of the particles 0.161 / 0.224; only beyond three times the odometry's noise,
//!   csail 0.159, aces unchanged, as none of its steps differ so much): csail's
//!   odometry carries the drift's 2 % heading bias on steps of 20 degrees, and paths
//!   that take it at random steps do not close the loops; the mixture at the steps
//!   where the scan's normals spread less than 0.1 or 0.2 of the larger eigenvalue (a
//!   corridor, as ICP's loop closure tests) instead: aces 0.497 / 0.512; a smaller
//!   base noise with the widening (1 %, 0.1 or 0.2 degrees): csail 0.125 / 0.136, aces
//!   0.851 / 0.774, intel 0.460 / 0.275; FastSLAM on loop-closed ICP's poses (the
//!   default `--register icp`; seeds 1-3, before the widening): aces 0.325, csail
//!   0.138, intel 0.143 against ICP's own 0.189 / 0.111 / 0.103, the filter's draws
//!   only adding noise to a trajectory that already agrees with its loops.
//! - *Choosing the path* (measured 2026-12-18). The particles' log weights restart at
//!   each resampling, so the largest weight at the end says which path fits the scans
//!   since the last resampling best (13-18 resamplings over csail's 406 scans). With
//!   1,000 particles on csail (the fifth model, ML, before the widening and the
//!   polish) the best path in the set in hindsight was at 0.077 / 0.107 m for seeds 1 /
//!   2 and the chosen one at 0.169 / 0.227. Each particle now also sums every step's
//!   increment to its log weight through resampling (`path_log_w`, the tempered
//!   likelihood of its whole path), and the final path is the one of largest sum:
//!   1,000 particles, the fifth model, csail 0.180 -> 0.142 (seeds 1-3, no widening)
//!   and 0.165 -> 0.148 (seeds 1-6, widened), aces 0.251 either way; 100 particles,
//!   model I: aces 0.306 -> 0.303, csail 0.333 -> 0.335.
//! - *One setting for every log* (2026-12-18; the README's `one_setting_table`): the
//!   fifth model with ML and 1,000 particles (`--motion icp --association ml
//!   --particles 1000`) is within issue 14's bound on the six logs over seeds 1-3,
//!   and on aces and csail over seeds 1-6 (0.251 against 0.278 m, 0.148 against 0.153
//!   m). Over seeds 7-12 csail is at 0.138, but aces at 0.479: seed 12's loop did not
//!   close (1.684 m; the others 0.14-0.36), so aces' mean over twelve seeds is 0.365
//!   and its median 0.22. Over seeds 13-18 aces is at 0.338 (seed 13: 1.129) and
//!   csail at 0.167, so over eighteen seeds csail's mean is 0.151, at its bound. Model
//!   I with 1,000 particles, whose aces seeds spread less (0.16-0.37 over twelve),
//!   misses csail (0.280).
//! - *Restarts* (`restarts`, 1; measured 2026-12-18, the one setting, drift seed 1).
//!   On aces the runs that diverge weigh least: over seeds 1-18 the two that left
//!   their loop open (1.69 and 1.13 m) had whole-path log weights of -865 and -864, the
//!   other sixteen -763 to -832. With `restarts: 3` the filter runs three times, the
//!   first with `seed` and the others with seeds drawn from it, and the path of
//!   largest whole-path weight over the three is kept: aces over seeds 1-6 0.251 ->
//!   0.189 m, every seed 0.15-0.22 (`restarts_keep_the_heaviest_run_on_aces`); but
//!   csail 0.148 -> 0.167, over its bound of 0.153: there the weights do not tell the
//!   better runs apart (over seeds 1-18 the five heaviest were at 0.115-0.179 m). With
//!   100 particles (without the polish, seeds 1-30, the best of groups of 3 / 5 / 10
//!   runs): aces 0.632 -> 0.266 / 0.257 / 0.237, csail 0.190 -> 0.202 / 0.184 / 0.188,
//!   intel 0.204 -> 0.191 / 0.197 / 0.183. So it is a setting for logs like aces, at
//!   the restarts' multiple of the time, and the default stays 1.
//!
//! *Association.* `mahalanobis` (the default) is the smallest Mahalanobis distance
//! within a chi-square gate, which is not the paper's nearest neighbour; `nn` is the
//! paper's (its s 4.2.1): the particle's position projected onto each known landmark's
//! line and onto the observed line (both in the world frame, the observed one from the
//! particle's pose; with FastSLAM 2.0 the proposal's mean), and the same landmark when
//! the two projections are close. Where it departs from the paper:
//! - The paper compares the *squared* distance of the projections with a threshold that
//!   its Table 2 gives as d_max = 0.5 (unit: metres); read here as a distance, the projections
//!   within `nn_max_m` = 0.5 m (squared distance under 0.25 m^2). The other reading,
//!   squared distance under 0.5 m^2, is `nn_max_m` = 0.707.
//! - The paper does not say which landmark wins when several are within the threshold;
//!   here the nearest, as the rule's name says.
//! - The candidates are those of every rule here: landmarks whose extent overlaps the
//!   segment (`extent_margin_m`; 0 gives the paper's infinite lines), seen from the
//!   line's side with `one_sided` (off by default), and within 1 m and 0.5 rad of the
//!   observation. The paper's NN has no angle test at all: without the 0.5 rad one, a
//!   particle within 0.35 m of a corner would take one of its walls for the other.
//! - A match's weight and EKF update are the other rules' (the observation's likelihood
//!   under the innovation covariance, tempered by `weight_exponent`; a new landmark
//!   contributes p0): the paper does not give its baseline's weight for an NN match.
//!
//! *A new landmark's covariance* is the observation's `(r_s, alpha_s)` covariance
//! carried into the world frame by the Jacobian of the inverse measurement model
//! (`new_landmark`), times `NEW_LANDMARK_INFLATION`: a line seen far from the world
//! origin keeps the sensor's precision along its normal. The three association rules
//! compared, before and after this: docs/design/registration.md.
//!
//! Paths are kept in a shared arena, so resampling copies indices. Particles are updated in parallel, each from its
//! own seeded stream, so the result does not depend on the number of threads.

use rayon::prelude::*;

use super::{compose, inverse};
use crate::geom::Point2;
use crate::geom::wrap_angle;
use crate::rng::SplitMix64;
use crate::scan::{Pose2, Scan};

/// Landmark association.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum Association {
    /// The IST paper's nearest neighbour: the landmark whose foot point from the
    /// particle's position (its projection onto the landmark's line) lies nearest the
    /// foot point on the observed line, if within `nn_max_m` (module docs,
    /// *Association*).
    Nn,
    /// The landmark of smallest Mahalanobis distance of the innovation, if within the
    /// chi-square gate `gate`.
    Mahalanobis,
    /// Maximum likelihood, a new landmark below p0.
    Ml,
}

/// Where each particle's new pose is drawn from.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum Proposal {
    /// FastSLAM 1.0: the odometry's motion model alone.
    Odometry,
    /// FastSLAM 2.0: the motion model updated by the scan's matched lines.
    Lines,
    /// FastSLAM 2.0 with the scan's points: the motion model updated by point-to-line
    /// matching of the scan's returns against the particle's landmarks (as gmapping's
    /// improved proposal matches against its grid), then by the matched lines.
    Scan,
}

/// What stands for the odometry.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum Motion {
    /// The logged poses.
    Odometry,
    /// Plain scan-to-map ICP's poses (no loop closure) from the logged ones, with the
    /// motion noise `icp_motion_*`, widened where the logged odometry disagrees
    /// (`icp_disagreement`): the IST paper's fifth model.
    Icp,
}

/// FastSLAM settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FastSlamConfig {
    /// Per-scan line extractor: `ransac`, `hough` (Nguyen et al.'s), `hough-ist` (the IST
    /// paper's Algorithm 2) or any other of [`crate::scan_lines`]. Default `ransac`.
    pub landmarks: String,
    /// Association rule. Default `mahalanobis` (module docs, *Association*).
    pub association: Association,
    /// Proposal distribution. Default `scan` (FastSLAM 2.0 with the scan's points and
    /// lines; module docs).
    pub proposal: Proposal,
    /// What stands for the odometry: the logged poses, or ICP's from them (the IST
    /// paper's model V; run by [`crate::register::fastslam_registration`]). Default
    /// odometry.
    pub motion: Motion,
    /// Particles. Default 100.
    pub particles: usize,
    /// Independent runs of the filter, each with its own seed (the first with `seed`);
    /// the path of largest whole-path weight over all of them is kept (module docs,
    /// *Restarts*). Default 1.
    pub restarts: usize,
    /// Seed. Default 1.
    pub seed: u64,
    /// Motion noise, share of the increment. Default 0.05.
    pub motion_share: f64,
    /// Motion noise added to every increment's translation, metres. Default 0.01.
    pub motion_floor_m: f64,
    /// Motion noise added to every increment's rotation, degrees. Default 0.5.
    pub motion_floor_deg: f64,
    /// `motion: icp`: the motion noise's share of ICP's increment, in place of
    /// `motion_share`. Default 0.02.
    pub icp_motion_share: f64,
    /// `motion: icp`: in place of `motion_floor_m`. Default 0.005.
    pub icp_motion_floor_m: f64,
    /// `motion: icp`: in place of `motion_floor_deg`. Default 0.2.
    pub icp_motion_floor_deg: f64,
    /// `motion: icp`: where ICP's increment and the odometry's differ on an axis by
    /// more than the odometry's own motion noise (`motion_share`, `motion_floor_m`,
    /// `motion_floor_deg`), that axis's motion noise grows by this share of the excess
    /// (module docs, *Where ICP and the odometry disagree*). 0: off. Default 1.
    pub icp_disagreement: f64,
    /// `association: mahalanobis`: the chi-square gate. Default 9.21 (99 % for two
    /// degrees of freedom).
    pub gate: f64,
    /// `association: nn`: the largest distance between the particle's projections onto
    /// the landmark's line and onto the observed line, metres. Default 0.5 (the IST
    /// paper's d_max).
    pub nn_max_m: f64,
    /// p0: the likelihood of a new landmark (ML threshold and weight). Default 0.01.
    pub new_likelihood: f64,
    /// A line matches a landmark only where its end points overlap the landmark's
    /// extent widened by this many metres; 0: landmarks are infinite lines, as in the
    /// paper. Default 1.
    pub extent_margin_m: f64,
    /// Each scan's likelihood enters the particle weights raised to this power (0 to 1;
    /// gmapping's `ogain` divides the log-likelihood the same way). Default 0.1: the
    /// lines of a scan are not independent and a disputed association alone moves a log
    /// weight by 8-10 (module docs).
    pub weight_exponent: f64,
    /// A landmark matches only lines seen from the side it was seen from (a wall's two
    /// faces are two landmarks); false: from either side, as in the paper. Default
    /// false (measured in the module docs: better on csail, worse on the office, intel
    /// and aces).
    pub one_sided: bool,
    /// Floor of the observation covariance: sigma r, metres. Default 0.03.
    pub sigma_r_m: f64,
    /// Floor of the observation covariance: sigma alpha, degrees. Default 2.
    pub sigma_alpha_deg: f64,
    /// A scan updates the filter only once the odometry has moved this far since the
    /// last scan that did, metres (or turned `update_deg`); the scans between get the
    /// particles' poses moved by the odometry, as gmapping's `linearUpdate`. 0: every
    /// scan updates. Default 0.2 (module docs).
    pub update_m: f64,
    /// See `update_m`, degrees. Default 5.
    pub update_deg: f64,
    /// `proposal: scan`: the weight of one scan point against a landmark, as a share of
    /// an independent measurement of sigma `sigma_r_m`. Default 0.1.
    pub scan_point_weight: f64,
    /// `proposal: scan`: Huber kernel width, metres. Default 0.05.
    pub scan_huber_m: f64,
    /// `proposal: scan`: Gauss-Newton iterations at most. Default 10.
    pub scan_iterations: usize,
    /// `proposal: scan`: how far a scan point may be from a landmark to pair with it in
    /// the first three iterations, metres. Default 1.
    pub scan_coarse_m: f64,
    /// `proposal: scan`: the same in the later iterations, metres; a point farther
    /// from every landmark counts in the weight as one this far. Default 0.3.
    pub scan_fine_m: f64,
    /// `proposal: scan`: the share of the scan points' fit (each point's squared
    /// distance to its landmark, at most `scan_fine_m`, over `sigma_r_m` squared, times
    /// `scan_point_weight`) in the particle's log weight, on top of the lines' and
    /// tempered as theirs. Default 0.1.
    pub scan_weight: f64,
    /// After the filter, refit every scan's pose to the chosen particle's final
    /// landmarks (module docs, *Polish*). Default true.
    pub polish: bool,
    /// `polish`: sigma of the prior about the filter's pose, metres. Default 0.05.
    pub polish_prior_m: f64,
    /// `polish`: the same for the heading, degrees. Default 1.
    pub polish_prior_deg: f64,
}

impl Default for FastSlamConfig {
    fn default() -> Self {
        FastSlamConfig {
            landmarks: "ransac".into(),
            association: Association::Mahalanobis,
            proposal: Proposal::Scan,
            motion: Motion::Odometry,
            particles: 100,
            restarts: 1,
            seed: 1,
            motion_share: 0.05,
            motion_floor_m: 0.01,
            motion_floor_deg: 0.5,
            icp_motion_share: 0.02,
            icp_motion_floor_m: 0.005,
            icp_motion_floor_deg: 0.2,
            icp_disagreement: 1.0,
            gate: 9.21,
            nn_max_m: 0.5,
            new_likelihood: 0.01,
            extent_margin_m: 1.0,
            one_sided: false,
            weight_exponent: 0.1,
            sigma_r_m: 0.03,
            sigma_alpha_deg: 2.0,
            update_m: 0.2,
            update_deg: 5.0,
            scan_point_weight: 0.1,
            scan_huber_m: 0.05,
            scan_iterations: 10,
            scan_coarse_m: 1.0,
            scan_fine_m: 0.3,
            scan_weight: 0.1,
            polish: true,
            polish_prior_m: 0.05,
            polish_prior_deg: 1.0,
        }
    }
}

type M2 = nalgebra::Matrix2<f64>;

#[derive(Debug, Clone, Copy)]
struct Landmark {
    r: f64,
    a: f64,
    /// `cos a` and `sin a`, kept with `a` (association reads them for every landmark).
    cos_a: f64,
    sin_a: f64,
    /// Covariance of `(r, a)`.
    p: M2,
    /// The extreme end points seen along the line so far, world frame.
    ends: [Point2; 2],
    /// The side the line was seen from: whether the sensor was on the far side of the
    /// line from the world origin (the predicted observation is flipped, see
    /// [`predict`]). A wall's face is seen from one side only; the face behind it is
    /// another landmark.
    flipped: bool,
    /// Whether a line seen from the other side has been matched to it too (only with
    /// `one_sided` off: a wall too thin to tell its faces apart).
    both_sides: bool,
}

impl Landmark {
    fn new(r: f64, a: f64, p: M2, ends: [Point2; 2]) -> Landmark {
        let (sin_a, cos_a) = a.sin_cos();
        Landmark {
            r,
            a,
            cos_a,
            sin_a,
            p,
            ends,
            flipped: false,
            both_sides: false,
        }
    }

    fn set_angle(&mut self, a: f64) {
        self.a = a;
        (self.sin_a, self.cos_a) = a.sin_cos();
    }
}

/// A line of the current scan, sensor frame.
#[derive(Debug, Clone, Copy)]
struct Observed {
    rs: f64,
    as_: f64,
    /// Covariance of `(rs, as_)`.
    cov: M2,
    /// End points.
    ends: [Point2; 2],
}

/// `ends` seen from `pose`, in the world frame.
fn ends_in_world(pose: &Pose2, ends: &[Point2; 2]) -> [Point2; 2] {
    ends.map(|q| super::apply(pose, &q))
}

/// The part of the direction of landmark `l` that `ends` span: `(min, max)`.
fn span(l: &Landmark, ends: &[Point2]) -> (f64, f64) {
    let d = (-l.sin_a, l.cos_a);
    ends.iter()
        .map(|q| q.x * d.0 + q.y * d.1)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
            (lo.min(t), hi.max(t))
        })
}

/// Whether the observed end points `world` (world frame) overlap the landmark's extent
/// widened by `margin` metres (`margin` 0: landmarks are infinite lines).
fn overlaps(l: &Landmark, world: &[Point2; 2], margin: f64) -> bool {
    if margin <= 0.0 {
        return true;
    }
    let (lo, hi) = span(l, &l.ends);
    let (olo, ohi) = span(l, world);
    olo <= hi + margin && ohi >= lo - margin
}

/// Widens the landmark's extent to cover `world`.
fn extend(l: &mut Landmark, world: &[Point2; 2]) {
    let all = [l.ends[0], l.ends[1], world[0], world[1]];
    let d = (-l.sin_a, l.cos_a);
    let t = |q: &Point2| q.x * d.0 + q.y * d.1;
    let lo = all.iter().min_by(|a, b| t(a).total_cmp(&t(b))).copied();
    let hi = all.iter().max_by(|a, b| t(a).total_cmp(&t(b))).copied();
    if let (Some(lo), Some(hi)) = (lo, hi) {
        l.ends = [lo, hi];
    }
}

#[derive(Debug, Clone)]
struct Particle {
    pose: Pose2,
    node: u32,
    landmarks: Vec<Landmark>,
    /// Log weight since the last resampling, which resets it.
    log_w: f64,
    /// Log weight of the particle's whole path: every step's increment to `log_w`,
    /// carried through resampling. What the final path is chosen by.
    path_log_w: f64,
}

/// The landmark `l` seen from `pose`: `(r_s, a_s, flipped)`.
fn predict(pose: &Pose2, l: &Landmark) -> (f64, f64, bool) {
    let rs = l.r - (pose.x_m * l.cos_a + pose.y_m * l.sin_a);
    let as_ = wrap_angle(l.a - pose.theta_rad);
    if rs < 0.0 {
        (-rs, wrap_angle(as_ + std::f64::consts::PI), true)
    } else {
        (rs, as_, false)
    }
}

/// A line `(r_s, a_s)` seen from `pose` in the world frame.
fn to_world(pose: &Pose2, rs: f64, as_: f64) -> (f64, f64) {
    let a = wrap_angle(as_ + pose.theta_rad);
    let r = rs + pose.x_m * a.cos() + pose.y_m * a.sin();
    if r < 0.0 {
        (-r, wrap_angle(a + std::f64::consts::PI))
    } else {
        (r, a)
    }
}

/// The predicted observation of landmark `l` from `pose`, its Jacobian `H` with respect
/// to `(r, a)`, and the innovation of the observed `(rs, as_)`.
/// Also returns whether the prediction is flipped (the side `pose` sees `l` from).
fn innovation(pose: &Pose2, l: &Landmark, rs: f64, as_: f64) -> (M2, V2, bool) {
    let (pr, pa, flip) = predict(pose, l);
    let sgn = if flip { -1.0 } else { 1.0 };
    // d r_s / d a = x sin a - y cos a; d a_s / d a = 1.
    let h = pose.x_m * l.sin_a - pose.y_m * l.cos_a;
    let jac = M2::new(sgn, sgn * h, 0.0, 1.0);
    (jac, V2::new(rs - pr, wrap_angle(as_ - pa)), flip)
}

type M3 = nalgebra::Matrix3<f64>;
type V2 = nalgebra::Vector2<f64>;

/// The Jacobian of the observation of `l` from `pose` with respect to the pose.
fn pose_jacobian(pose: &Pose2, l: &Landmark) -> nalgebra::Matrix2x3<f64> {
    let (_, _, flip) = predict(pose, l);
    let sgn = if flip { -1.0 } else { 1.0 };
    // r_s = r - (x cos a + y sin a), a_s = a - theta (both flipped together).
    nalgebra::Matrix2x3::new(-sgn * l.cos_a, -sgn * l.sin_a, 0.0, 0.0, 0.0, -1.0)
}

/// A landmark an observed line was matched to.
struct Match {
    index: usize,
    /// Log-likelihood of the observation.
    ll: f64,
    /// Innovation and its covariance.
    nu: V2,
    s: M2,
}

/// Step 3 for one observed line `(rs, as_)` with covariance `rcov`, seen from `pose`
/// whose own covariance is `pose_cov` (zero for FastSLAM 1.0): the matched landmark,
/// or `None` for a new one.
fn associate(
    landmarks: &[Landmark],
    pose: &Pose2,
    pose_cov: &M3,
    o: &Observed,
    cfg: &FastSlamConfig,
    ln_p0: f64,
) -> Option<Match> {
    let (rs, as_, rcov) = (o.rs, o.as_, &o.cov);
    let world = ends_in_world(pose, &o.ends);
    // The paper's NN: the particle's position projected onto the observed line (world
    // frame), `foot`, against its projection onto each landmark's.
    let (ro, ao) = to_world(pose, rs, as_);
    let here = Point2::new(pose.x_m, pose.y_m);
    let foot = |r: f64, (s, c): (f64, f64)| {
        let e = here.x * c + here.y * s - r;
        Point2::new(here.x - e * c, here.y - e * s)
    };
    let observed_foot = foot(ro, ao.sin_cos());
    let mut best: Option<(Match, f64)> = None; // (match, its distance: d2 or squared metres)
    for (i, l) in landmarks.iter().enumerate() {
        let (jac, nu, flip) = innovation(pose, l, rs, as_);
        if nu[0].abs() > 1.0
            || nu[1].abs() > 0.5
            || (cfg.one_sided && flip != l.flipped)
            || !overlaps(l, &world, cfg.extent_margin_m)
        {
            continue;
        }
        let hx = pose_jacobian(pose, l);
        let s = jac * l.p * jac.transpose() + rcov + hx * pose_cov * hx.transpose();
        let Some(si) = s.try_inverse() else { continue };
        let d2 = (nu.transpose() * si * nu)[0];
        let ll =
            -0.5 * d2 - 0.5 * s.determinant().max(1e-300).ln() - (2.0 * std::f64::consts::PI).ln();
        let dist = match cfg.association {
            Association::Nn => (foot(l.r, (l.sin_a, l.cos_a)) - observed_foot).norm_squared(),
            Association::Mahalanobis => d2,
            Association::Ml => -ll,
        };
        if best.as_ref().is_none_or(|(_, bd)| dist < *bd) {
            best = Some((
                Match {
                    index: i,
                    ll,
                    nu,
                    s,
                },
                dist,
            ));
        }
    }
    best.filter(|(m, dist)| match cfg.association {
        Association::Nn => *dist < cfg.nn_max_m * cfg.nn_max_m,
        Association::Mahalanobis => *dist < cfg.gate,
        Association::Ml => m.ll > ln_p0,
    })
    .map(|(m, _)| m)
}

/// Step 4's landmark part: the EKF update of `l` by the line `o` seen from `pose`.
fn update_landmark(l: &mut Landmark, pose: &Pose2, o: &Observed) {
    let (rs, as_, rcov) = (o.rs, o.as_, &o.cov);
    extend(l, &ends_in_world(pose, &o.ends));
    let (jac, nu, flip) = innovation(pose, l, rs, as_);
    l.both_sides |= flip != l.flipped;
    let s = jac * l.p * jac.transpose() + rcov;
    let Some(si) = s.try_inverse() else { return };
    let gain = l.p * jac.transpose() * si;
    let dx = gain * nu;
    l.r += dx[0];
    let mut a = wrap_angle(l.a + dx[1]);
    l.p = (M2::identity() - gain * jac) * l.p;
    if l.r < 0.0 {
        l.r = -l.r;
        a = wrap_angle(a + std::f64::consts::PI);
        l.flipped = !l.flipped;
    }
    l.set_angle(a);
}

/// A new landmark's covariance is the observation's carried into the world frame,
/// times this. Each particle's landmarks are conditioned on its own path, so FastSLAM
/// needs none in principle (Montemerlo et al. initialise with `J R J^T`); the factor
/// is kept because every setting of the module docs was measured with it (the
/// Jacobian's fix changes what it multiplies; another factor has not been measured).
const NEW_LANDMARK_INFLATION: f64 = 4.0;

/// A new landmark from the line `o` seen from `pose`: the inverse measurement model
/// ([`to_world`]), `a = a_s + theta`, `r = r_s + x cos a + y sin a` (negated, with `a`
/// turned by pi, where that is negative), and its covariance `J cov J^T` times
/// [`NEW_LANDMARK_INFLATION`], where `J`, the Jacobian of `(r, a)` with respect to
/// `(r_s, a_s)`, is `[[s, -h], [0, 1]]` with `h = x sin a - y cos a` of the final `a`
/// and `s = -1` where `r` was negated (the inverse of [`innovation`]'s `H`). Without
/// `J`, the world-frame `r` of a line seen far from the origin would be as precise as
/// the sensor's `r_s`, while its angle's error moves it by `h` times as much.
fn new_landmark(pose: &Pose2, o: &Observed) -> Landmark {
    let (r, a) = to_world(pose, o.rs, o.as_);
    // to_world negates r (and turns a by pi) where the line's r from the origin comes
    // out negative: then r_s enters the world-frame r with the sign -1.
    let (sr, cr) = wrap_angle(o.as_ + pose.theta_rad).sin_cos();
    let s = if o.rs + pose.x_m * cr + pose.y_m * sr < 0.0 {
        -1.0
    } else {
        1.0
    };
    let (sin_a, cos_a) = a.sin_cos();
    let h = pose.x_m * sin_a - pose.y_m * cos_a;
    let jac = M2::new(s, -h, 0.0, 1.0);
    let p = jac * o.cov * jac.transpose() * NEW_LANDMARK_INFLATION;
    let mut l = Landmark::new(
        r,
        a,
        (p + p.transpose()) * 0.5,
        ends_in_world(pose, &o.ends),
    );
    l.flipped = predict(pose, &l).2;
    l
}

/// Steps 3 and 4 of FastSLAM 1.0 for one observed line: associate, then update the
/// landmark's EKF and the particle's weight, or add a landmark.
/// Returns whether the line matched a landmark.
fn observe(p: &mut Particle, o: &Observed, cfg: &FastSlamConfig, ln_p0: f64) -> bool {
    match associate(&p.landmarks, &p.pose, &M3::zeros(), o, cfg, ln_p0) {
        Some(m) => {
            p.log_w += cfg.weight_exponent * m.ll;
            let pose = p.pose;
            update_landmark(&mut p.landmarks[m.index], &pose, o);
            true
        }
        None => {
            p.log_w += cfg.weight_exponent * ln_p0;
            p.landmarks.push(new_landmark(&p.pose, o));
            false
        }
    }
}

/// One FastSLAM 2.0 step of a particle (Montemerlo et al., "FastSLAM 2.0", 2003): the
/// predicted pose `mean` with covariance `cov` is updated by each observed line in turn
/// (an EKF on the pose, the landmark's uncertainty added to the observation's), the
/// particle's weight gains each line's likelihood under the pose's covariance before
/// its update, the pose is drawn from the result, and the landmarks are then updated
/// from the drawn pose. Returns how many lines matched a landmark.
fn observe_all(
    p: &mut Particle,
    mut mean: Pose2,
    mut cov: M3,
    lines: &[Observed],
    cfg: &FastSlamConfig,
    ln_p0: f64,
    rng: &mut SplitMix64,
) -> usize {
    let mut matched: Vec<Option<usize>> = Vec::with_capacity(lines.len());
    for o in lines {
        let m = associate(&p.landmarks, &mean, &cov, o, cfg, ln_p0);
        let Some(m) = m else {
            p.log_w += cfg.weight_exponent * ln_p0;
            matched.push(None);
            continue;
        };
        p.log_w += cfg.weight_exponent * m.ll;
        matched.push(Some(m.index));
        let hx = pose_jacobian(&mean, &p.landmarks[m.index]);
        let Some(si) = m.s.try_inverse() else {
            continue;
        };
        let gain = cov * hx.transpose() * si;
        let dx = gain * m.nu;
        mean = Pose2 {
            x_m: mean.x_m + dx[0],
            y_m: mean.y_m + dx[1],
            theta_rad: wrap_angle(mean.theta_rad + dx[2]),
        };
        cov = (M3::identity() - gain * hx) * cov;
        cov = (cov + cov.transpose()) * 0.5;
    }
    let (z0, z1, z2) = (rng.normal(), rng.normal(), rng.normal());
    p.pose = match cov.cholesky() {
        Some(c) => {
            let d = c.l() * nalgebra::Vector3::new(z0, z1, z2);
            Pose2 {
                x_m: mean.x_m + d[0],
                y_m: mean.y_m + d[1],
                theta_rad: wrap_angle(mean.theta_rad + d[2]),
            }
        }
        None => mean,
    };
    let pose = p.pose;
    let hits = matched.iter().filter(|m| m.is_some()).count();
    for (o, m) in lines.iter().zip(matched) {
        match m {
            Some(i) => update_landmark(&mut p.landmarks[i], &pose, o),
            None => p.landmarks.push(new_landmark(&pose, o)),
        }
    }
    hits
}

/// The scan-matching proposal: the pose that best fits the scan points `pts` (sensor
/// frame) to the landmarks' segments under the Gaussian prior `(mean, cov)` of the
/// motion, by Gauss-Newton with a Huber kernel. Returns the pose, its covariance (the
/// inverse of the Hessian at the optimum: the Laplace approximation of the proposal)
/// and the points' misfit (each point's squared distance to its landmark, at most
/// `scan_fine_m`, over `sigma_r_m` squared, times `scan_point_weight`).
fn match_points(
    landmarks: &[Landmark],
    pts: &[Point2],
    mean: Pose2,
    cov: M3,
    cfg: &FastSlamConfig,
) -> (Pose2, M3, f64) {
    let info = cfg.scan_point_weight / cfg.sigma_r_m.powi(2);
    let (coarse, fine) = (cfg.scan_coarse_m, cfg.scan_fine_m);
    let Some(prior_info) = cov.try_inverse() else {
        return (mean, cov, 0.0);
    };
    // Each point's candidate landmarks, found once from the prior's pose: those it lies
    // near (with slack for the corrections to come, wider for far points, which a turn
    // moves more) and that face the sensor (a face is seen from its own side only).
    let world: Vec<Point2> = pts.iter().map(|q| super::apply(&mean, q)).collect();
    let far = Point2::new(f64::INFINITY, f64::INFINITY);
    let (lo, hi) = crate::geom::bounds(&world).unwrap_or((far, -far));
    let pad = coarse + 1.0;
    let facing: Vec<(&Landmark, (f64, f64))> = landmarks
        .iter()
        .filter(|l| {
            let (a, b) = (l.ends[0], l.ends[1]);
            a.x.min(b.x) <= hi.x + pad
                && a.x.max(b.x) >= lo.x - pad
                && a.y.min(b.y) <= hi.y + pad
                && a.y.max(b.y) >= lo.y - pad
                && (l.both_sides || predict(&mean, l).2 == l.flipped)
        })
        .map(|l| (l, span(l, &l.ends)))
        .collect();
    let mut offsets = Vec::with_capacity(pts.len() + 1);
    let mut cands: Vec<(&Landmark, (f64, f64))> = Vec::new();
    offsets.push(0);
    for (q, w) in pts.iter().zip(&world) {
        let slack = 0.5 + 0.03 * q.x.hypot(q.y);
        for &(l, (lo, hi)) in &facing {
            let t = -l.sin_a * w.x + l.cos_a * w.y;
            let e = l.cos_a * w.x + l.sin_a * w.y - l.r;
            if e.abs() < coarse + slack && t > lo - 0.2 - slack && t < hi + 0.2 + slack {
                cands.push((l, (lo, hi)));
            }
        }
        offsets.push(cands.len());
    }
    let mut x = mean;
    let mut hess = prior_info;
    let mut cost = 0.0;
    for it in 0..cfg.scan_iterations {
        let dmax = if it < 3 { coarse } else { fine };
        let (s, c) = x.theta_rad.sin_cos();
        let mut a = prior_info;
        let mut g = prior_info
            * nalgebra::Vector3::new(
                x.x_m - mean.x_m,
                x.y_m - mean.y_m,
                wrap_angle(x.theta_rad - mean.theta_rad),
            );
        cost = 0.0;
        for (i, q) in pts.iter().enumerate() {
            let w = Point2::new(x.x_m + c * q.x - s * q.y, x.y_m + s * q.x + c * q.y);
            let mut best: Option<(f64, &Landmark)> = None;
            for &(l, (lo, hi)) in &cands[offsets[i]..offsets[i + 1]] {
                let t = -l.sin_a * w.x + l.cos_a * w.y;
                let e = l.cos_a * w.x + l.sin_a * w.y - l.r;
                if t >= lo - 0.2
                    && t <= hi + 0.2
                    && e.abs() < dmax
                    && best.is_none_or(|(be, _)| e.abs() < be.abs())
                {
                    best = Some((e, l));
                }
            }
            let Some((e, l)) = best else {
                cost += fine * fine * info;
                continue;
            };
            cost += e.abs().min(fine).powi(2) * info;
            let k = super::huber_weight(e, cfg.scan_huber_m);
            // d w / d theta = (-s qx - c qy, c qx - s qy).
            let jt = l.cos_a * (-s * q.x - c * q.y) + l.sin_a * (c * q.x - s * q.y);
            let j = nalgebra::Vector3::new(l.cos_a, l.sin_a, jt);
            a += j * j.transpose() * (k * info);
            g += j * (k * info * e);
        }
        hess = a;
        let Some(dx) = a.try_inverse().map(|ai| -(ai * g)) else {
            break;
        };
        x = Pose2 {
            x_m: x.x_m + dx[0],
            y_m: x.y_m + dx[1],
            theta_rad: wrap_angle(x.theta_rad + dx[2]),
        };
        if it >= 3 && dx[0].hypot(dx[1]) < 1e-4 && dx[2].abs() < 1e-5 {
            break;
        }
    }
    match hess.try_inverse() {
        Some(c) => (x, (c + c.transpose()) * 0.5, cost),
        None => (mean, cov, 0.0),
    }
}

/// What FastSLAM did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct FastSlamStats {
    /// Landmarks of the best particle.
    pub landmarks: usize,
    /// Resamplings.
    pub resamplings: usize,
    /// Lines observed over all scans.
    pub observed_lines: usize,
    /// Share of the observed lines matched to a landmark, over all particles.
    pub matched_share: f64,
    /// The last scans on which the final particles' paths differ: before them, every
    /// particle descends from one ancestor, so the filter can no longer correct those
    /// poses (resampling depletes the path history; Bailey et al., "Consistency of the
    /// FastSLAM algorithm", 2006).
    pub diverse_scans: usize,
    /// With `polish`: the mean distance the final pass moved a pose, metres.
    pub polish_shift_m: f64,
}

/// The particle set at the end of a run, the arena of their paths and the figures.
struct Filtered {
    parts: Vec<Particle>,
    arena: Vec<(u32, Pose2)>,
    stats: FastSlamStats,
}

/// Runs the filter over `scans`, whose poses are the motion: the logged odometry, or,
/// with `odometry` given (`motion: icp`), ICP's poses from those logged ones. `None`
/// for an unknown extractor.
fn filter(scans: &[Scan], cfg: &FastSlamConfig, odometry: Option<&[Pose2]>) -> Option<Filtered> {
    let extractor = crate::scan_lines::by_name(&cfg.landmarks)?;
    let common = crate::scan_lines::Common::default();
    let odom: Vec<Pose2> = scans.iter().map(|s| s.world_from_sensor).collect();
    let n = cfg.particles.max(1);
    let mut arena: Vec<(u32, Pose2)> = vec![(u32::MAX, odom.first().copied().unwrap_or_default())];
    let mut master = SplitMix64::new(cfg.seed);
    let mut parts: Vec<Particle> = (0..n)
        .map(|_| Particle {
            pose: odom.first().copied().unwrap_or_default(),
            node: 0,
            landmarks: Vec::new(),
            log_w: 0.0,
            path_log_w: 0.0,
        })
        .collect();
    let mut stats = FastSlamStats::default();
    let mut matched = 0usize;
    let (sr2, sa2) = (
        cfg.sigma_r_m.powi(2),
        cfg.sigma_alpha_deg.to_radians().powi(2),
    );
    let ln_p0 = cfg.new_likelihood.max(1e-300).ln();
    let mut last = 0;
    crate::progress::start("scans filtered", Some(scans.len() as u64));
    for k in 0..scans.len() {
        crate::progress::advance(1);
        let inc = if k == 0 {
            Pose2::default()
        } else {
            compose(&inverse(&odom[last]), &odom[k])
        };
        if k > 0
            && inc.x_m.hypot(inc.y_m) < cfg.update_m
            && inc.theta_rad.abs() < cfg.update_deg.to_radians()
        {
            // Too little motion to update: every particle's path moves by the odometry.
            for p in &mut parts {
                arena.push((p.node, compose(&p.pose, &inc)));
                p.node = (arena.len() - 1) as u32;
            }
            continue;
        }
        // The motion noise, per axis of the increment: x, y, heading.
        let len = inc.x_m.hypot(inc.y_m);
        let noise = match odometry {
            None => [
                cfg.motion_share * len + cfg.motion_floor_m,
                cfg.motion_share * len + cfg.motion_floor_m,
                cfg.motion_share * inc.theta_rad.abs() + cfg.motion_floor_deg.to_radians(),
            ],
            Some(logged) => icp_noise(&inc, &compose(&inverse(&logged[last]), &logged[k]), cfg),
        };
        last = k;
        // Lines of this scan, sensor frame.
        let pts = crate::scan_lines::scan_points(&scans[k]);
        let mut rng =
            crate::scan_lines::Rng::new(cfg.seed ^ (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let lines: Vec<Observed> =
            crate::scan_lines::extract_scan(extractor.as_ref(), &pts, true, &common, &mut rng)
                .iter()
                .map(|l| {
                    let c = l.cov;
                    Observed {
                        rs: l.line.r_m,
                        as_: l.line.alpha_rad,
                        cov: M2::new(c[0][0].max(sr2), c[0][1], c[1][0], c[1][1].max(sa2)),
                        ends: [l.start, l.end],
                    }
                })
                .collect();
        stats.observed_lines += lines.len();
        let sample = sample_points(&pts);
        let seeds: Vec<u64> = (0..n).map(|_| master.next_u64()).collect();
        let before: Vec<f64> = parts.iter().map(|p| p.log_w).collect();
        matched += parts
            .par_iter_mut()
            .zip(seeds)
            .map(|(p, seed)| {
                let mut rng = SplitMix64::new(seed);
                let [sx, sy, sa] = noise;
                match cfg.proposal {
                    Proposal::Odometry => {
                        if k > 0 {
                            let noisy = Pose2 {
                                x_m: inc.x_m + sx * rng.normal(),
                                y_m: inc.y_m + sy * rng.normal(),
                                theta_rad: inc.theta_rad + sa * rng.normal(),
                            };
                            p.pose = compose(&p.pose, &noisy);
                        }
                        lines.iter().filter(|o| observe(p, o, cfg, ln_p0)).count()
                    }
                    Proposal::Lines | Proposal::Scan => {
                        // The increment's noise, turned into the world frame.
                        let (mean, cov) = if k > 0 {
                            let (s, c) = p.pose.theta_rad.sin_cos();
                            let g = M3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
                            let q = M3::from_diagonal(&nalgebra::Vector3::new(
                                sx * sx,
                                sy * sy,
                                sa * sa,
                            ));
                            (compose(&p.pose, &inc), g * q * g.transpose())
                        } else {
                            (p.pose, M3::zeros())
                        };
                        let (mean, cov) = if cfg.proposal == Proposal::Scan && k > 0 {
                            let (m, c, cost) = match_points(&p.landmarks, &sample, mean, cov, cfg);
                            p.log_w -= 0.5 * cfg.scan_weight * cfg.weight_exponent * cost;
                            (m, c)
                        } else {
                            (mean, cov)
                        };
                        observe_all(p, mean, cov, &lines, cfg, ln_p0, &mut rng)
                    }
                }
            })
            .sum::<usize>();
        for (p, b) in parts.iter_mut().zip(before) {
            p.path_log_w += p.log_w - b;
        }
        // Paths.
        for p in &mut parts {
            arena.push((p.node, p.pose));
            p.node = (arena.len() - 1) as u32;
        }
        // Resample on the effective sample size.
        let max = parts
            .iter()
            .map(|p| p.log_w)
            .fold(f64::NEG_INFINITY, f64::max);
        let w: Vec<f64> = parts.iter().map(|p| (p.log_w - max).exp()).collect();
        let sum: f64 = w.iter().sum();
        let neff = sum * sum / w.iter().map(|x| x * x).sum::<f64>().max(1e-300);
        if neff < 0.5 * n as f64 {
            stats.resamplings += 1;
            let step = sum / n as f64;
            let mut u = master.next_f64() * step;
            let (mut i, mut acc) = (0usize, w[0]);
            let mut next = Vec::with_capacity(n);
            for _ in 0..n {
                while u > acc && i + 1 < n {
                    i += 1;
                    acc += w[i];
                }
                let mut q = parts[i].clone();
                q.log_w = 0.0;
                next.push(q);
                u += step;
            }
            parts = next;
        }
    }
    stats.matched_share = matched as f64 / (stats.observed_lines * n).max(1) as f64;
    stats.diverse_scans = diverse_scans(&arena, parts.iter().map(|p| p.node).collect());
    Some(Filtered {
        parts,
        arena,
        stats,
    })
}

/// `motion: icp`: the motion noise (sigmas) of ICP's increment `inc` (x, y, heading),
/// widened on each axis by `icp_disagreement` times the excess of its difference from
/// the odometry's increment `odo` over the odometry's own noise there, added in
/// quadrature.
fn icp_noise(inc: &Pose2, odo: &Pose2, cfg: &FastSlamConfig) -> [f64; 3] {
    let len = inc.x_m.hypot(inc.y_m);
    let st = cfg.icp_motion_share * len + cfg.icp_motion_floor_m;
    let sa = cfg.icp_motion_share * inc.theta_rad.abs() + cfg.icp_motion_floor_deg.to_radians();
    let odo_t = cfg.motion_share * odo.x_m.hypot(odo.y_m) + cfg.motion_floor_m;
    let odo_a = cfg.motion_share * odo.theta_rad.abs() + cfg.motion_floor_deg.to_radians();
    let excess = |d: f64, z: f64| cfg.icp_disagreement * (d.abs() - z).max(0.0);
    [
        st.hypot(excess(inc.x_m - odo.x_m, odo_t)),
        st.hypot(excess(inc.y_m - odo.y_m, odo_t)),
        sa.hypot(excess(wrap_angle(inc.theta_rad - odo.theta_rad), odo_a)),
    ]
}

/// The path of the particle whose last node is `node`, one pose per scan.
fn path_of(arena: &[(u32, Pose2)], mut node: u32, scans: usize) -> Vec<Pose2> {
    let mut path = Vec::with_capacity(scans);
    while node != u32::MAX && path.len() < scans {
        let (parent, pose) = arena[node as usize];
        path.push(pose);
        node = parent;
    }
    path.reverse();
    path
}

/// Registers `scans` in place by FastSLAM with line landmarks; their logged poses are the
/// odometry. The trajectory is the path of largest whole-path weight at the end (module
/// docs, *Choosing the path*), polished with `polish`.
pub fn fastslam(scans: &mut [Scan], cfg: &FastSlamConfig) -> FastSlamStats {
    let filtered = restarted(scans, cfg, None);
    finish(scans, filtered, cfg)
}

/// [`fastslam`] on ICP's poses (`motion: icp`): `scans` hold plain ICP's poses from the
/// logged `odometry` (one pose per scan), whose increments are the motion, with the
/// noise `icp_motion_*` widened where the odometry disagrees (`icp_disagreement`).
/// [`crate::register::fastslam_registration`] runs the ICP first.
///
/// # Panics
/// If `odometry` does not hold one pose per scan.
pub fn fastslam_on_icp(
    scans: &mut [Scan],
    cfg: &FastSlamConfig,
    odometry: &[Pose2],
) -> FastSlamStats {
    let filtered = restarted(scans, cfg, Some(odometry));
    finish(scans, filtered, cfg)
}

/// The filter `cfg.restarts` times (at least once), the first with `cfg.seed` and each
/// later one with a seed drawn from it; the run whose best particle has the largest
/// whole-path weight (the earlier among equals).
///
/// # Panics
/// If `odometry` does not hold one pose per scan.
fn restarted(scans: &[Scan], cfg: &FastSlamConfig, odometry: Option<&[Pose2]>) -> Option<Filtered> {
    if let Some(o) = odometry {
        assert_eq!(o.len(), scans.len(), "one odometry pose per scan");
    }
    let mut seeds = SplitMix64::new(cfg.seed ^ 0x0005_EED0_F2E5_7A27);
    let mut best: Option<(f64, Filtered)> = None;
    for r in 0..cfg.restarts.max(1) {
        let seed = if r == 0 { cfg.seed } else { seeds.next_u64() };
        let run = FastSlamConfig {
            seed,
            ..cfg.clone()
        };
        let f = filter(scans, &run, odometry)?;
        let w = f
            .parts
            .iter()
            .map(|p| p.path_log_w)
            .fold(f64::NEG_INFINITY, f64::max);
        if best.as_ref().is_none_or(|(bw, _)| w > *bw) {
            best = Some((w, f));
        }
    }
    best.map(|(_, f)| f)
}

/// The chosen particle's path into `scans`, polished.
fn finish(scans: &mut [Scan], filtered: Option<Filtered>, cfg: &FastSlamConfig) -> FastSlamStats {
    let Some(Filtered {
        parts,
        arena,
        mut stats,
    }) = filtered
    else {
        return FastSlamStats::default();
    };
    let best = parts
        .iter()
        .enumerate()
        .max_by(|a, b| {
            a.1.path_log_w
                .total_cmp(&b.1.path_log_w)
                .then(b.0.cmp(&a.0))
        })
        .map(|(i, _)| i)
        .unwrap_or(0);
    stats.landmarks = parts[best].landmarks.len();
    let path = path_of(&arena, parts[best].node, scans.len());
    for (s, p) in scans.iter_mut().zip(path) {
        s.world_from_sensor = p;
    }
    if cfg.polish {
        stats.polish_shift_m = polish(scans, &parts[best].landmarks, cfg);
    }
    stats
}

/// The final pass: each scan's pose refitted to the chosen particle's landmarks at the
/// end (`match_points` under a prior of `polish_prior_m` and `polish_prior_deg` about
/// the filter's pose, pairs within `scan_fine_m` throughout). The filter's poses are
/// draws from each step's proposal, fitted to the landmarks as they were then; the
/// landmarks at the end have seen every scan. Returns the mean distance a pose moved.
fn polish(scans: &mut [Scan], landmarks: &[Landmark], cfg: &FastSlamConfig) -> f64 {
    let fit = FastSlamConfig {
        scan_coarse_m: cfg.scan_fine_m,
        ..cfg.clone()
    };
    let (sp, sa) = (cfg.polish_prior_m, cfg.polish_prior_deg.to_radians());
    let prior = M3::from_diagonal(&nalgebra::Vector3::new(sp * sp, sp * sp, sa * sa));
    // Collected in scan order and summed in that order: a parallel float sum would
    // depend on how the work was split, so on the number of threads.
    let moved: Vec<f64> = scans
        .par_iter_mut()
        .map(|s| {
            let pts = sample_points(&crate::scan_lines::scan_points(s));
            let before = s.world_from_sensor;
            let (pose, _, _) = match_points(landmarks, &pts, before, prior, &fit);
            s.world_from_sensor = pose;
            (pose.x_m - before.x_m).hypot(pose.y_m - before.y_m)
        })
        .collect();
    moved.iter().sum::<f64>() / scans.len().max(1) as f64
}

/// About 120 of a scan's returns, evenly spread: what the scan proposal fits.
fn sample_points(pts: &[Point2]) -> Vec<Point2> {
    let step = (pts.len() / 120).max(1);
    pts.iter().step_by(step).copied().collect()
}

/// Every final particle's whole-path log weight and path, in particle order, for
/// analysis: how close the particle set came to a reference trajectory, whichever
/// particle the weights pick. The same filter as [`fastslam`], which returns the path
/// of largest weight among these (then polished, with `polish`; these are the
/// filter's own). With `odometry`, as [`fastslam_on_icp`] (`scans` hold ICP's poses).
///
/// # Panics
/// If `odometry` does not hold one pose per scan.
pub fn final_paths(
    scans: &[Scan],
    cfg: &FastSlamConfig,
    odometry: Option<&[Pose2]>,
) -> Vec<(f64, Vec<Pose2>)> {
    let Some(f) = restarted(scans, cfg, odometry) else {
        return Vec::new();
    };
    f.parts
        .iter()
        .map(|p| (p.path_log_w, path_of(&f.arena, p.node, scans.len())))
        .collect()
}

/// How many of the last path nodes the paths ending at `nodes` take before they meet in
/// one ancestor (all paths in `arena` have one node per scan, so they step back together).
fn diverse_scans(arena: &[(u32, Pose2)], mut nodes: Vec<u32>) -> usize {
    let mut back = 0;
    loop {
        nodes.sort_unstable();
        nodes.dedup();
        if nodes.len() <= 1 || nodes[0] == u32::MAX {
            return back;
        }
        back += 1;
        for n in &mut nodes {
            *n = arena[*n as usize].0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ICP's motion noise widens only on the axis where ICP's increment and the
    /// odometry's differ by more than the odometry's own noise, by the excess.
    #[test]
    fn icp_noise_widens_where_the_odometry_disagrees() {
        let cfg = FastSlamConfig::default();
        let icp = Pose2 {
            x_m: 1.0,
            y_m: 0.0,
            theta_rad: 0.0,
        };
        let base = icp_noise(&icp, &icp, &cfg);
        let st = cfg.icp_motion_share + cfg.icp_motion_floor_m;
        assert!((base[0] - st).abs() < 1e-12 && (base[1] - st).abs() < 1e-12);
        assert!((base[2] - cfg.icp_motion_floor_deg.to_radians()).abs() < 1e-12);
        // Within the odometry's noise (5 % of 1 m plus 1 cm): no change.
        let near = Pose2 { x_m: 1.05, ..icp };
        assert_eq!(icp_noise(&icp, &near, &cfg), base);
        // 0.16 m along x: beyond the odometry's noise of its 1.16 m step, on x alone.
        let far = Pose2 { x_m: 1.16, ..icp };
        let w = icp_noise(&icp, &far, &cfg);
        let excess = 0.16 - (cfg.motion_share * 1.16 + cfg.motion_floor_m);
        assert!((w[0] - st.hypot(excess)).abs() < 1e-9, "{w:?}");
        assert_eq!((w[1], w[2]), (base[1], base[2]));
        // Off: the plain noise.
        let off = FastSlamConfig {
            icp_disagreement: 0.0,
            ..cfg.clone()
        };
        assert_eq!(icp_noise(&icp, &far, &off), base);
    }

    fn landmark(r: f64, a: f64, ends: [(f64, f64); 2]) -> Landmark {
        Landmark::new(
            r,
            a,
            M2::identity() * 1e-4,
            ends.map(|(x, y)| Point2::new(x, y)),
        )
    }

    /// The pose Jacobian against central differences of the predicted observation, on
    /// both sides of the line (the flipped case too).
    #[test]
    fn pose_jacobian_matches_differences() {
        let l = landmark(2.0, 0.7, [(0.0, 0.0), (1.0, 1.0)]);
        for pose in [
            Pose2 {
                x_m: 0.3,
                y_m: -0.2,
                theta_rad: 0.4,
            },
            Pose2 {
                x_m: 3.0,
                y_m: 2.5,
                theta_rad: -1.1,
            },
        ] {
            let jac = pose_jacobian(&pose, &l);
            let h = 1e-6;
            for j in 0..3 {
                let mut plus = pose;
                let mut minus = pose;
                match j {
                    0 => (plus.x_m += h, minus.x_m -= h),
                    1 => (plus.y_m += h, minus.y_m -= h),
                    _ => (plus.theta_rad += h, minus.theta_rad -= h),
                };
                let (rp, ap, _) = predict(&plus, &l);
                let (rm, am, _) = predict(&minus, &l);
                let dr = (rp - rm) / (2.0 * h);
                let da = wrap_angle(ap - am) / (2.0 * h);
                assert!((jac[(0, j)] - dr).abs() < 1e-6, "{pose:?} {j}: {jac} {dr}");
                assert!((jac[(1, j)] - da).abs() < 1e-6, "{pose:?} {j}: {jac} {da}");
            }
        }
    }

    /// Paths that split at the second scan differ on the last two; one path, or all
    /// particles at one node, on none.
    #[test]
    fn diverse_scans_counts_back_to_the_common_ancestor() {
        let p = Pose2::default();
        // 0 <- 1 <- {2 <- 4, 3 <- 5}: two paths of three scans that share the first.
        let arena = vec![(u32::MAX, p), (0, p), (1, p), (1, p), (2, p), (3, p)];
        assert_eq!(diverse_scans(&arena, vec![4, 5]), 2);
        assert_eq!(diverse_scans(&arena, vec![4, 4]), 0);
        assert_eq!(diverse_scans(&arena, vec![5]), 0);
        // Paths that never meet differ on every scan.
        let arena = vec![(u32::MAX, p), (u32::MAX, p), (0, p), (1, p)];
        assert_eq!(diverse_scans(&arena, vec![2, 3]), 2);
    }

    /// A segment matches a landmark only near its extent, and a match widens the extent.
    #[test]
    fn extents_gate_and_grow() {
        // The line y = 1 (normal angle 90 degrees), seen from x = 0 to 2.
        let mut l = landmark(1.0, std::f64::consts::FRAC_PI_2, [(0.0, 1.0), (2.0, 1.0)]);
        let near = [Point2::new(2.5, 1.0), Point2::new(4.0, 1.0)];
        let far = [Point2::new(5.0, 1.0), Point2::new(7.0, 1.0)];
        assert!(overlaps(&l, &near, 1.0));
        assert!(!overlaps(&l, &far, 1.0));
        assert!(overlaps(&l, &far, 0.0), "margin 0: infinite lines");
        extend(&mut l, &near);
        assert!(overlaps(&l, &far, 1.0), "the extent now reaches x = 4");
        let (lo, hi) = span(&l, &l.ends);
        assert!((hi - lo - 4.0).abs() < 1e-12, "{lo} {hi}");
    }

    /// The sensor-frame line `x = x_s` at normal angle `as_`, seen from `y0` to `y1`, with
    /// the floor covariance.
    fn seen(rs: f64, as_: f64, x_s: f64, (y0, y1): (f64, f64)) -> Observed {
        Observed {
            rs,
            as_,
            cov: M2::from_diagonal(&V2::new(0.03f64.powi(2), 2f64.to_radians().powi(2))),
            ends: [Point2::new(x_s, y0), Point2::new(x_s, y1)],
        }
    }

    fn one_sided() -> FastSlamConfig {
        FastSlamConfig {
            one_sided: true,
            ..FastSlamConfig::default()
        }
    }

    /// The two faces of a 10 cm wall, seen from either side, are two landmarks; with
    /// `one_sided` off the back face matches the front face's landmark.
    #[test]
    fn a_wall_is_seen_from_one_side() {
        use crate::register::tests::pose;
        let ln_p0 = 0.01f64.ln();
        // The front face x = 2, seen from the origin.
        let lm = new_landmark(&Pose2::default(), &seen(2.0, 0.0, 2.0, (-1.0, 1.0)));
        // The back face x = 2.1, seen from (4, 0) facing +x: behind the sensor.
        let b = pose(4.0, 0.0, 0.0);
        let back = seen(1.9, std::f64::consts::PI, -1.9, (-1.0, 1.0));
        let one = one_sided();
        assert!(associate(&[lm], &b, &M3::zeros(), &back, &one, ln_p0).is_none());
        // The front face again, from the origin's side, matches.
        let again = seen(1.5, 0.0, 1.5, (-1.2, 0.8));
        let near = pose(0.5, 0.2, 0.0);
        assert!(associate(&[lm], &near, &M3::zeros(), &again, &one, ln_p0).is_some());
        let two = FastSlamConfig {
            one_sided: false,
            ..one
        };
        assert!(associate(&[lm], &b, &M3::zeros(), &back, &two, ln_p0).is_some());
    }

    /// A landmark whose line passes the origin during an update turns its
    /// representation round (r >= 0) and keeps the side it was seen from.
    #[test]
    fn the_side_survives_a_flip_of_the_representation() {
        // The line x = 0.01 seen from (1, 0) facing -x: r = 0.01, just beside the origin.
        let from = crate::register::tests::pose(1.0, 0.0, std::f64::consts::PI);
        let ahead = |rs: f64| seen(rs, 0.0, rs, (-1.0, 1.0));
        let mut lm = new_landmark(&from, &ahead(0.99));
        assert!(lm.flipped && predict(&from, &lm).2, "{lm:?}");
        // Seen at x = -0.05 instead: the updates move r through zero.
        for _ in 0..5 {
            update_landmark(&mut lm, &from, &ahead(1.05));
        }
        assert!(lm.r >= 0.0 && lm.a.abs() > 3.0, "turned round: {lm:?}");
        assert!(!lm.flipped && !predict(&from, &lm).2, "{lm:?}");
        let cfg = one_sided();
        assert!(associate(&[lm], &from, &M3::zeros(), &ahead(1.05), &cfg, 0.01f64.ln()).is_some());
    }

    /// Issue 34: a line first seen 10 m from the world origin. Its world-frame `(r,
    /// alpha)` covariance must carry the sensor's through the inverse measurement model,
    /// so that from the pose it was seen from it predicts the observation as precisely
    /// as the sensor saw it (sigma r of centimetres, not the 0.7 m of the sensor-frame
    /// covariance taken as the world's); and a cupboard front 0.5 m before that wall,
    /// seen from there, is then a new landmark under the Mahalanobis gate, while the wall
    /// seen again from nearby still matches.
    #[test]
    fn a_landmark_seen_far_from_the_origin_keeps_the_sensor_s_precision() {
        use crate::register::tests::pose;
        // 10 m along x, facing +y; the wall y = 2 straight ahead, from x = 9 to 11.
        let from = pose(10.0, 0.0, std::f64::consts::FRAC_PI_2);
        let wall = seen(2.0, 0.0, 2.0, (-1.0, 1.0));
        let lm = new_landmark(&from, &wall);
        assert!((lm.r - 2.0).abs() < 1e-9 && (lm.a - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        let (jac, _, _) = innovation(&from, &lm, wall.rs, wall.as_);
        let predicted = jac * lm.p * jac.transpose();
        let sigma_r = predicted[(0, 0)].sqrt();
        let sensor = wall.cov[(0, 0)].sqrt();
        assert!(
            sigma_r < 3.0 * sensor,
            "predicted sigma r {sigma_r} m from where it was seen, sensor {sensor} m"
        );
        let cfg = FastSlamConfig {
            association: Association::Mahalanobis,
            ..FastSlamConfig::default()
        };
        let ln_p0 = cfg.new_likelihood.ln();
        let cupboard = seen(1.5, 0.0, 1.5, (-0.5, 0.5));
        let m = associate(&[lm], &from, &M3::zeros(), &cupboard, &cfg, ln_p0);
        assert!(
            m.is_none(),
            "the cupboard 0.5 m before the wall matched it (S {})",
            m.map(|m| m.s).unwrap_or_default()
        );
        // The wall again, from 30 cm and a degree away: the same landmark.
        let near = pose(10.3, 0.2, std::f64::consts::FRAC_PI_2 + 1f64.to_radians());
        let (rs, as_, _) = predict(&near, &lm);
        let again = seen(rs, as_, rs, (-1.0, 1.0));
        assert!(associate(&[lm], &near, &M3::zeros(), &again, &cfg, ln_p0).is_some());
    }

    /// A new landmark's covariance is the observation's (inflated by
    /// [`NEW_LANDMARK_INFLATION`]) carried by the Jacobian of [`to_world`], taken here by
    /// central differences, on both sides of the world origin (the flipped case too).
    #[test]
    fn new_landmark_covariance_follows_the_inverse_measurement_model() {
        use crate::register::tests::pose;
        let cov = M2::new(4e-4, 1e-5, 1e-5, 2e-3);
        for (from, rs, as_) in [
            (pose(10.0, 0.0, 1.2), 2.0, 0.3),
            (pose(-3.0, 7.0, -2.0), 1.4, -0.6),
            // The line passes between the pose and the origin: r flips sign.
            (pose(5.0, 0.0, 0.0), 1.0, std::f64::consts::PI),
        ] {
            let o = Observed {
                rs,
                as_,
                cov,
                ends: [Point2::new(rs, -1.0), Point2::new(rs, 1.0)],
            };
            let lm = new_landmark(&from, &o);
            let h = 1e-6;
            let d = |drs: f64, das: f64| {
                let (rp, ap) = to_world(&from, rs + drs, as_ + das);
                let (rm, am) = to_world(&from, rs - drs, as_ - das);
                V2::new((rp - rm) / (2.0 * h), wrap_angle(ap - am) / (2.0 * h))
            };
            let (c0, c1) = (d(h, 0.0), d(0.0, h));
            let j = M2::new(c0[0], c1[0], c0[1], c1[1]);
            let want = j * cov * j.transpose() * NEW_LANDMARK_INFLATION;
            assert!(
                (lm.p - want).abs().max() < 1e-6 * want.abs().max(),
                "{from:?}: {} against {want}",
                lm.p
            );
        }
    }

    fn with_association(association: Association) -> FastSlamConfig {
        FastSlamConfig {
            association,
            ..FastSlamConfig::default()
        }
    }

    /// The paper's NN matches by the distance of the particle's projections onto the two
    /// lines, within `nn_max_m` (0.5 m), whatever the covariances; the Mahalanobis gate
    /// refuses a well-known wall 0.4 m off; and NN takes the nearest of two candidates.
    #[test]
    fn nn_is_the_paper_s_projection_distance() {
        use crate::register::tests::pose;
        let ln_p0 = 0.01f64.ln();
        let from = pose(0.0, 0.0, 0.0);
        let wall = landmark(2.0, 0.0, [(2.0, -1.0), (2.0, 1.0)]);
        let nn = with_association(Association::Nn);
        let gate = with_association(Association::Mahalanobis);
        let at = |x: f64| seen(x, 0.0, x, (-1.0, 1.0));
        let m = |cfg: &FastSlamConfig, lms: &[Landmark], o: &Observed| {
            associate(lms, &from, &M3::zeros(), o, cfg, ln_p0).map(|m| m.index)
        };
        assert_eq!(m(&nn, &[wall], &at(2.4)), Some(0));
        assert_eq!(m(&gate, &[wall], &at(2.4)), None, "d2 160 against 9.21");
        assert_eq!(m(&nn, &[wall], &at(2.6)), None);
        // A line 0.3 rad off, seen from (1, 1): the projections of (1, 1) onto x = 2, at
        // (2, 1), and onto the observed line are 0.46 m apart.
        let tilted = pose(1.0, 1.0, 0.0);
        let o = seen(1.0 + 0.3 / 0.3f64.cos(), 0.3, 1.3, (-0.5, 0.5));
        let (r, a) = to_world(&tilted, o.rs, o.as_);
        let foot = |r: f64, a: f64| {
            let e = a.cos() + a.sin() - r;
            Point2::new(1.0 - e * a.cos(), 1.0 - e * a.sin())
        };
        let d = (foot(r, a) - foot(2.0, 0.0)).norm();
        assert!((d - 0.46).abs() < 0.01, "{d}");
        let tilted_match = |cfg: &FastSlamConfig| {
            associate(&[wall], &tilted, &M3::zeros(), &o, cfg, ln_p0).map(|m| m.index)
        };
        assert_eq!(tilted_match(&nn), Some(0));
        let tight = FastSlamConfig {
            nn_max_m: 0.45,
            ..nn.clone()
        };
        assert_eq!(tilted_match(&tight), None);
        // The nearer of two walls 0.3 m apart, either way round.
        let behind = landmark(2.3, 0.0, [(2.3, -1.0), (2.3, 1.0)]);
        assert_eq!(m(&nn, &[wall, behind], &at(2.25)), Some(1));
        assert_eq!(m(&nn, &[behind, wall], &at(2.05)), Some(1));
    }

    /// Maximum likelihood weighs a landmark's spread as well as its distance: a wall
    /// known to a millimetre, seen 6 cm off (2 sigma of the sensor), against a vague
    /// landmark (sigma r 0.5 m) 1 cm off. ML takes the wall (log-likelihood 3.0 against
    /// 1.1); both nearest-neighbour rules take the vague one. So a test that ML passes
    /// fails when ML is replaced by either.
    #[test]
    fn ml_weighs_the_spread_where_nn_takes_the_nearest() {
        use crate::register::tests::pose;
        let ln_p0 = 0.01f64.ln();
        let from = pose(0.0, 0.0, 0.0);
        let mut wall = landmark(2.06, 0.0, [(2.06, -1.0), (2.06, 1.0)]);
        wall.p = M2::identity() * 1e-6;
        let mut vague = landmark(2.01, 0.0, [(2.01, -1.0), (2.01, 1.0)]);
        vague.p = M2::from_diagonal(&V2::new(0.25, 0.01));
        let o = seen(2.0, 0.0, 2.0, (-1.0, 1.0));
        let pick = |a: Association| {
            associate(
                &[vague, wall],
                &from,
                &M3::zeros(),
                &o,
                &with_association(a),
                ln_p0,
            )
            .map(|m| (m.index, m.ll))
        };
        let (ml, ll) = pick(Association::Ml).unwrap();
        assert_eq!(ml, 1, "ML took the vague landmark");
        assert!((ll - 3.0).abs() < 0.1, "{ll}");
        assert_eq!(pick(Association::Mahalanobis).map(|m| m.0), Some(0));
        assert_eq!(pick(Association::Nn).map(|m| m.0), Some(0));
    }

    /// Two crossing walls, `x = 2` and `y = 1.5`, known from y -3 to 3 and x -3 to 3, and
    /// the true pose they are seen from in the pose-correction tests.
    fn corner() -> ([Landmark; 2], Pose2) {
        let walls = [
            landmark(2.0, 0.0, [(2.0, -3.0), (2.0, 3.0)]),
            landmark(1.5, std::f64::consts::FRAC_PI_2, [(-3.0, 1.5), (3.0, 1.5)]),
        ];
        let truth = Pose2 {
            x_m: 0.2,
            y_m: -0.1,
            theta_rad: 0.05,
        };
        (walls, truth)
    }

    /// Scan points of the walls `x = 2` (y from -2 to 2) and `y = 1.5` (x from -2 to
    /// 1.9), seen from `truth`, in the sensor frame.
    fn corner_points(truth: &Pose2) -> Vec<Point2> {
        let inv = inverse(truth);
        (0..40)
            .map(|i| Point2::new(2.0, -2.0 + 0.1 * f64::from(i)))
            .chain((0..39).map(|i| Point2::new(-2.0 + 0.1 * f64::from(i), 1.5)))
            .map(|w| super::super::apply(&inv, &w))
            .collect()
    }

    /// The scan-matching proposal pulls a prediction 18 cm and 3 degrees off back onto
    /// two known, crossing walls, and its covariance is far tighter than the prior's.
    #[test]
    fn scan_proposal_matches_points_to_landmarks() {
        let (walls, truth) = corner();
        let guess = Pose2 {
            x_m: 0.35,
            y_m: 0.0,
            theta_rad: 0.0,
        };
        let prior = M3::from_diagonal(&nalgebra::Vector3::new(0.04, 0.04, 0.01));
        let cfg = FastSlamConfig::default();
        let (pose, cov, misfit) = match_points(&walls, &corner_points(&truth), guess, prior, &cfg);
        let err = (pose.x_m - truth.x_m).hypot(pose.y_m - truth.y_m);
        assert!(err < 0.01, "{pose:?}");
        assert!((pose.theta_rad - truth.theta_rad).abs() < 0.002, "{pose:?}");
        assert!(cov[(0, 0)] < 0.01 * prior[(0, 0)], "{cov}");
        assert!(misfit < 1.0, "{misfit}");
        // Without landmarks the prior is all there is.
        let (alone, same, _) = match_points(&[], &corner_points(&truth), guess, prior, &cfg);
        assert_eq!((alone, same), (guess, prior));
    }

    /// The final polish moves scans that are a few centimetres and a degree off back
    /// onto the landmarks, and reports how far it moved them.
    #[test]
    fn polish_refits_the_poses_to_the_landmarks() {
        let (walls, truth) = corner();
        // A scan of the two walls from `truth`, beams every degree over +-80 degrees:
        // the range along sensor angle `a` to the nearer wall.
        let ray = |a: f64| {
            let (s, c) = (truth.theta_rad + a).sin_cos();
            let tx = if c > 1e-9 {
                (2.0 - truth.x_m) / c
            } else {
                f64::INFINITY
            };
            let ty = if s > 1e-9 {
                (1.5 - truth.y_m) / s
            } else {
                f64::INFINITY
            };
            tx.min(ty) as f32
        };
        let scan = |off: Pose2| Scan {
            stamp_s: 0.0,
            world_from_sensor: off,
            angle_min_rad: (-80.0f64).to_radians(),
            angle_increment_rad: 1.0f64.to_radians(),
            ranges_m: (0..161)
                .map(|i| ray(f64::from(i - 80).to_radians()))
                .collect(),
        };
        let off = Pose2 {
            x_m: truth.x_m + 0.04,
            y_m: truth.y_m - 0.03,
            theta_rad: truth.theta_rad + 1.0f64.to_radians(),
        };
        let mut scans = vec![scan(off), scan(truth)];
        let moved = polish(&mut scans, &walls, &FastSlamConfig::default());
        let err = |p: Pose2| {
            (
                (p.x_m - truth.x_m).hypot(p.y_m - truth.y_m),
                (p.theta_rad - truth.theta_rad).abs(),
            )
        };
        // The prior about the filter's pose holds a little of the offset back.
        let (d, a) = err(scans[0].world_from_sensor);
        assert!(d < 0.01 && a < 0.2f64.to_radians(), "{:?}", scans[0]);
        let (d, a) = err(scans[1].world_from_sensor);
        assert!(d < 1e-3 && a < 1e-4, "{:?}", scans[1]);
        // The first scan moved about 5 cm, the second not at all.
        assert!((moved - 0.025).abs() < 0.005, "{moved}");
    }

    /// A landmark seen from the far side of its line does not pull the scan: a face
    /// is seen from its own side only.
    #[test]
    fn scan_proposal_ignores_faces_seen_from_behind() {
        let mut back = landmark(2.0, 0.0, [(2.0, -3.0), (2.0, 3.0)]);
        back.flipped = true; // recorded as seen from x > 2
        let truth = Pose2::default();
        let guess = Pose2 {
            x_m: 0.1,
            y_m: 0.0,
            theta_rad: 0.0,
        };
        let prior = M3::from_diagonal(&nalgebra::Vector3::new(0.04, 0.04, 0.01));
        let pts = corner_points(&truth);
        let (pose, _, _) = match_points(&[back], &pts, guess, prior, &FastSlamConfig::default());
        assert_eq!(pose, guess);
        back.flipped = false;
        let (pose, _, _) = match_points(&[back], &pts, guess, prior, &FastSlamConfig::default());
        assert!(pose.x_m.abs() < 0.01, "{pose:?}");
    }

    /// FastSLAM 2.0's pose update pulls a displaced prediction back onto two known,
    /// crossing walls.
    #[test]
    fn lines_proposal_corrects_the_pose() {
        let (walls, truth) = corner();
        let lines: Vec<Observed> = walls
            .iter()
            .map(|w| {
                let (rs, as_, _) = predict(&truth, w);
                let inv = inverse(&truth);
                Observed {
                    rs,
                    as_,
                    cov: M2::from_diagonal(&V2::new(1e-4, 1e-4)),
                    ends: ends_in_world(&inv, &w.ends),
                }
            })
            .collect();
        let mut p = Particle {
            pose: Pose2::default(),
            node: 0,
            landmarks: walls.to_vec(),
            log_w: 0.0,
            path_log_w: 0.0,
        };
        let guess = Pose2 {
            x_m: 0.35,
            y_m: 0.05,
            theta_rad: 0.2,
        };
        let cov = M3::from_diagonal(&nalgebra::Vector3::new(0.04, 0.04, 0.01));
        let cfg = FastSlamConfig::default();
        let mut rng = SplitMix64::new(3);
        observe_all(
            &mut p,
            guess,
            cov,
            &lines,
            &cfg,
            cfg.new_likelihood.ln(),
            &mut rng,
        );
        let err = (p.pose.x_m - truth.x_m).hypot(p.pose.y_m - truth.y_m);
        assert!(err < 0.05, "{:?}", p.pose);
        assert!(
            (p.pose.theta_rad - truth.theta_rad).abs() < 0.04,
            "{:?}",
            p.pose
        );
        assert_eq!(p.landmarks.len(), 2, "both lines matched");
    }
}
