"""Every tuned constant of the estimator and the stroke planner, in one place, with its reason.

Each group is a frozen dataclass whose fields carry their value and, in the
field's metadata, why it has that value (``why``) and where it was chosen
(``chosen``: ``"library"`` for values set on the fifteen library objects
before the generated objects existed, ``"physics"`` for values that follow from
the robot, the sensor or the method, ``"tuned"`` for values chosen by
``benchmarks/tune_generalise.py`` on the generated objects of
:data:`TUNING_SEEDS`). The modules read their defaults from the instances
below (``FILTER``, ``SUPERVOXELS``, ``ASSOCIATION``, ``MIXTURE``, ``SPATIAL``,
``COLOUR``, ``PLANNER``, ``SIDE``; the mixture's regularisation is
:class:`friction_model.gmm.GMMRegularization`, listed here too), so a value
changes here or nowhere: the library's keyword defaults, the command line's
defaults and the service schema's defaults are all read from them.
:func:`describe` lists them all (``benchmarks/tune_generalise.py --list`` prints
that list); the groups of the mesher (:mod:`meshing.params`) and the grasp
planner (:mod:`grasp_service.params`) use the same :func:`fgrasp_core.params.param` fields, and
``docs/parameters.md`` is generated from all of them
(:func:`grasp_service.params.parameters_markdown`).

Seeds: the generated objects of :data:`TUNING_SEEDS` are the tuning range,
the only objects any value here was chosen on; ``fgrasp experiment
generalise`` reports on :data:`HELD_OUT_FIRST_SEED` onwards by default and
says so when a run overlaps the tuning range. No value is chosen on the object
it is scored on.
"""

from __future__ import annotations

from dataclasses import dataclass

from fgrasp_core.params import describe_groups, param

__all__ = ["TUNING_SEEDS", "HELD_OUT_FIRST_SEED", "FilterParams",
           "SupervoxelParams", "AssociationParams", "MixtureParams", "SpatialParams",
           "ColourParams", "PlannerParams", "SideStrokeParams", "FILTER", "SUPERVOXELS",
           "ASSOCIATION", "MIXTURE", "SPATIAL", "COLOUR", "PLANNER", "SIDE", "groups",
           "describe"]

#: Seeds of the generated objects (``robot_bridge.objects.generator``) the "tuned"
#: values were chosen on (``benchmarks/tune_generalise.py``).
TUNING_SEEDS = range(0, 30)
#: First seed of the held-out objects ``fgrasp experiment generalise`` reports on.
HELD_OUT_FIRST_SEED = 1000


@dataclass(frozen=True)
class AssociationParams:
    """Which haptic samples are used and which point each belongs to
    (:mod:`friction_model.association`, :mod:`friction_model.haptics`)."""

    min_normal_force: float = param(
        0.5, "N: below it the Coulomb ratio is sensor noise over nothing (0.05 N noise per "
        "axis)", "physics")
    max_distance: float = param(
        0.01, "m: depth noise (a few mm) plus the point spacing of a 5 mm voxel grid, with "
        "margin; farther samples were off the visible surface", "physics")
    edge_radius: float = param(
        0.008, "m: the visual and the haptic edge were seen up to ~8 mm apart in simulated "
        "captures (a 12 mm fingertip ridge on a side face)")
    edge_color_jump: float = param(
        0.2, "RGB distance that counts as a change of material (colour noise is 0.02-0.05)")
    force_ratio: float = param(
        2.0, "steady band of a force-controlled stroke: a 5 N stroke shows 4.3-5.2 N steady, "
        "0-1.3 N at lift-off over a step, 17-26 N at the impact that follows", "physics")
    max_mu: float = param(
        3.0, "largest believable ratio: rubber-rubber is 2.0 (GraspIt! table); more is a snag",
        "physics")
    edge_share: float = param(
        0.1, "share of the neighbours across a colour edge that marks a sample as an edge one")
    surface_normal_min_angle: float = param(
        8.0, "deg between the cloud's fitted normal at a contact and the press below which "
        "the press split stands: the plane fitted over 8 mm of a 3-view capture is off by a "
        "few degrees on a flat face, and a 3-degree error moves mu by ~0.05", "physics")
    surface_normal_max_angle: float = param(
        50.0, "deg beyond which the fitted normal is an edge or a stray point, not the face "
        "the finger pressed (the robot presses no face tilted more than 40 deg); both are for "
        "split_on_surface, which a rounded fingertip needs and the simulated flat pad does "
        "not", "physics")
    locate_contacts: bool = param(
        True, "find each sample's contact along the fingertip's ridge on the captured cloud "
        "and split its force about the cloud's normal there, when the trace carries the "
        "force, press and ridge (friction_model.contact); on the tuning seeds' replayed "
        "strokes 15 % of samples sat over another material than the one touched",
        "tuned")
    footprint_edges: bool = param(
        True, "set aside, as edge samples, those whose possibly-touching stretch of the "
        "fingertip covers two colours: a rigid flat tip square to a face touches at one end "
        "or the other by a fraction of a mm of tilt the cloud cannot see, 14.5 mm from the "
        "recorded point", "tuned")
    contact_half_width: float = param(
        0.0055, "m across the ridge a cloud point may lie and be under the fingertip: the "
        "flat tip's half width (franka_panda finger.obj)", "physics")
    contact_height_tolerance: float = param(
        0.0003, "m below the highest point of the surface fitted under the ridge a stretch of "
        "it may stand and still touch: the contact's penetration and the pad's give (a few "
        "tenths of a mm)", "physics")
    contact_relief: float = param(
        0.001, "m the surface fitted under the fingertip's ridge must vary along it before "
        "one end is taken to touch rather than the whole ridge: the capture's depth noise "
        "over ~100 points leaves a few tenths of a mm of the fit uncertain", "physics")
    contact_depth_band: float = param(
        0.006, "m behind the proudest points under the ridge beyond which points are another "
        "face (the top behind a side face's rim): a 3 cm crest falls 3.6 mm over the half "
        "ridge, a 10 deg face 2.6 mm", "physics")
    split_on_motion: bool = param(
        True, "split each sample's measured force about the finger's own motion "
        "(friction_model.haptics.split_on_motion): friction opposes the slip, and the "
        "fingertip slides along the face whatever its tilt, so f_t is the force along "
        "the motion and f_n the rest; the press split reads a face tilted by a from the "
        "press as tan(atan(mu) + a). Measured on validation seeds 2000-2029 (82 "
        "material readings of 10+ samples against the generated truth): median |log "
        "ratio| 0.091 -> 0.030, p90 0.669 -> 0.298, within 20 % 73 -> 84 %", "tuned")
    motion_window: float = param(
        0.004, "m of path over which split_on_motion takes the finger's direction of motion "
        "(the force loop's height jitter averages out over a few samples 1 mm apart); "
        "chosen on validation seeds 2000-2029 over 2 / 4 / 8 / 16 mm: median |log ratio| "
        "0.036 / 0.030 / 0.033 / 0.035, p90 0.30 / 0.30 / 0.29 / 0.53", "tuned")
    contact_resplit: bool = param(
        False, "split each sample's force about the cloud's normal at its located contact: "
        "off, because on the tuning seeds' replayed strokes it changed the per-material "
        "median reading error little (mean 0.068 with it above 5 deg, 0.068 without; median "
        "0.013 against 0.020, p90 0.20 against 0.22) while on the library's yellow mug, "
        "whose raised band meets the glaze in one colour, it read the band's step as a "
        "tilted face (unexplored MAE 0.028 -> 0.049)", "library")
    contact_min_angle: float = param(
        5.0, "deg between the cloud's normal at a located contact and the press above which "
        "the force is split about the cloud's normal: on the tuning seeds' replayed strokes "
        "3-6 deg did equally (per-material median reading error 0.068-0.070), 8 deg "
        "0.079, the press split alone 0.083; a 5 deg tilt moves mu 0.5 by ~0.11", "tuned")
    contact_normal_radius: float = param(
        0.008, "m round a located contact of the plane fitted for its normal (as "
        "split_on_surface; 12 mm did worse on the tuning seeds' replayed strokes, 0.075-0.083)",
        "tuned")
    readmit_starved: bool = param(
        True, "give a colour class the stroke crossed but the edge tests starved (fewer "
        "than SPATIAL.min_class_samples kept) back its set-aside samples of the class's own "
        "colour that pass the milder readmit_edge_radius test, in the spatial model "
        "(MIXTURE.readmit_starved for the mixture): on the tuning seeds' runs the edge "
        "radius and the footprint test set aside 361 of the 434 samples recorded over such "
        "classes (68 were transients, 5 kept), and the class stayed at the prior although "
        "its friction was measured; on, seed 20 0.032 -> 0.023 and no object worse",
        "tuned")
    readmit_edge_radius: float = param(
        0.004, "m: a set-aside sample comes back only with no colour edge this close to its "
        "point; on the tuning seeds' recorded strokes 3-5 mm did alike (seed 20 0.032 -> "
        "0.023, no object worse), 0 (every set-aside sample) gave seed 8's blue class the "
        "readings of the yellow beside it (0.102 -> 0.314)", "tuned")
    readmit_footprint: bool = param(
        True, "a sample set aside because its fingertip footprint covers two colours may "
        "come back: on the tuning seeds every starved class's set-aside samples had a "
        "two-coloured footprint (none came back without it), and readmit_edge_radius keeps "
        "those whose point is away from the edge", "tuned")
    edge_k: int = param(
        96, "neighbours searched round a sample: reaches edge_radius in a merged 3-view "
        "capture (~2 mm spacing); 24 stopped at ~4 mm and missed edges")


@dataclass(frozen=True)
class FilterParams:
    """The scene filter before anything is fitted (:mod:`friction_model.filtering`):
    support plane, distance crop, statistical outliers."""

    plane_distance: float = param(
        0.005, "m: the table plane's RANSAC band; Kinect-like depth noise is ~2 mm at 0.6 m, "
        "and a 1 cm knife blade must survive it")
    max_distance: float = param(
        1.5, "m from the base origin beyond which points are background: the Panda reaches "
        "0.855 m, so a table-top scene lies well inside")
    outlier_k: int = param(8, "neighbours of the statistical outlier test")
    outlier_std: float = param(2.5, "SDs beyond which a point's mean neighbour distance is an "
                                 "outlier")
    ransac_iterations: int = param(1000, "RANSAC trials of the support-plane fit (open3d's "
                                      "segment_plane)")


@dataclass(frozen=True)
class SupervoxelParams:
    """Supervoxels (:mod:`friction_model.supervoxels`), the regions one stroke teaches
    about."""

    voxel_resolution: float = param(
        0.005, "m: the paper's authors used 5-8 mm voxels; 5 mm keeps a 1 cm band two voxels "
        "wide")
    seed_resolution: float = param(
        0.03, "m: the authors used 3-10 cm seeds; 3 cm regions are small enough that a "
        "stroke's region says little about the far side of the object")
    color_importance: float = param(0.2, "VCCS weights (PCL tutorial defaults 0.2 / 0.4 / 1.0)")
    spatial_importance: float = param(0.4, "VCCS weight of the distance term")
    normal_importance: float = param(1.0, "VCCS weight of the normal term")
    color_scale: float = param(0.2, "the RGB distance counted as one unit of colour difference "
                                 "(VCCS's m)")
    min_seed_voxels: int = param(4, "a seed cell with fewer occupied voxels gets no seed, as "
                                 "VCCS drops seeds in sparse, noisy places")


@dataclass(frozen=True)
class MixtureParams:
    """The visuo-haptic mixture and its fit (:mod:`friction_model.gmm`,
    :class:`friction_model.FrictionEstimator`); the floors that keep it well posed are
    :class:`friction_model.gmm.GMMRegularization` (group ``mixture_regularization``)."""

    max_materials: int = param(4, "BIC tries 1..4 materials: the objects have 2-3, plus the "
                               "background")
    max_iter: int = param(200, "EM iterations at most; a fit stopped there warns "
                            "(ConvergenceWarning)")
    tol: float = param(1e-4, "EM has converged when the log-likelihood changes by less than "
                          "this times the number of observations")
    max_visual_points: int = param(1000, "explored points the mixture is fitted on at most "
                                      "(a seeded subsample): EM time stays bounded on a "
                                      "dense capture")
    readmit_starved: bool = param(
        False, "fit the mixture on the samples re-admitted for a starved colour class too "
        "(ASSOCIATION.readmit_starved; the spatial model uses them either way): off, because "
        "on the tuning seeds' recorded strokes (benchmarks/screen_readmit.py) the mixture "
        "made of them, with their edge regions' mixed colours, a broad component that also "
        "claimed a colour no stroke touched (seed 8: unexplored MAE 0.102 -> 0.178; in the "
        "spatial model only it stays 0.102)", "tuned")


@dataclass(frozen=True)
class SpatialParams:
    """The Gaussian-process refinement over regions (:mod:`friction_model.spatial`)."""

    length_scale: float = param(
        0.08, "m: spatial correlation length of the residual (a cork trivet's halves are "
        "~9 cm across); tuned on seeds 0-29 over 0.04 / 0.08: within-2-SD 0.531 either way "
        "at the chosen SDs, 0.08 gives 5 of 11 never-touched materials 3x the touched SD "
        "against 2", "tuned")
    color_scale: float = param(0.15, "RGB distance over which the residual stays correlated")
    residual_sd: float = param(
        0.2, "friction spread colour does not explain, before any nearby stroke; tuned on "
        "seeds 0-29 over 0.1 / 0.15 / 0.2 (two generated materials of one colour differ by "
        "up to 1.1): mean within-2-SD 0.531 against 0.467 with the library's 0.1; round two "
        "(tune_generalise.py --estimator) over 0.1 / 0.15 / 0.2 again: 0.2", "tuned")
    noise_sd: float = param(
        0.1, "SD of one friction sample: sensor noise and the finger's edge effects; tuned "
        "on seeds 0-29 over 0.05 / 0.1 (strokes on curved faces read 10-30 % off)", "tuned")
    unexplained_sd: float = param(
        0.6, "friction SD at least given to a colour class no stroke touched (the colour "
        "model lends it the nearest learned material's variance); tuned on seeds 0-29 over "
        "0 / 0.3 / 0.45 / 0.6 (0.6: two SDs span the generator's whole 0.1-1.2 from any "
        "estimate): within-2-SD 0.531 for all, 6 of 11 never-touched materials at 3x the "
        "touched SD against 5 (the touched materials' median SD is 0.16-0.33: most of "
        "their surface is far from the stroke, residual_sd 0.2); round two over 0.45 / 0.6: "
        "0.6", "tuned")
    unexplained_prior_weight: float = param(
        0.5, "how far the friction of a colour class no stroke touched moves from the colour "
        "model's (the nearest learned material's) towards prior_mu; tuned on seeds 0-29 over "
        "0 / 0.5 / 1: 0.5 (median unexplored MAE 0.152 against 0.157 with 0 and 0.164 with 1, "
        "coverage equal)", "tuned")
    reading_error_sd: float = param(
        0.1, "model error of a touched region's reading: SD of its median sample about the "
        "region's true friction that more samples do not average away (the samples share "
        "the contact's association, the split's normal and the sensor's bias; the replayed "
        "strokes of the tuning seeds put the mean reading error at 0.115: association "
        "0.062, normal 0.054, sensor 0.024), added as a variance to each region's "
        "observation noise, so it widens surface near a stroke and leaves far surface (the "
        "GP prior) as it was; tuned on seeds 0-29 (benchmarks/calibrate_sd.py) over 0-0.25 "
        "as the smallest value whose mean within-2-SD share reaches 0.9: 0.904 at 0.1 "
        "against 0.826 at 0 (near the strokes 0.86 against 0.54), never-touched materials "
        "at 3x the touched SD 9 of 11 either way (8 at 0.15); the errors' likelihood "
        "peaks at 0.25 or beyond, which leaves 6 of 11; re-checked with the force split "
        "about the finger's motion (calibrate_sd_motion_split.json, tuning seeds): the "
        "coverage rule would now take 0.02 (within 2 SD 0.910), the likelihood peaks at "
        "0.15, 0.1 gives 0.951, never-touched at 3x 8 of 10 for every value up to 0.15; "
        "kept", "tuned")
    min_class_samples: int = param(
        5, "samples a colour class must hold to count as touched: fewer are a contact "
        "located across an edge, of which the mixture makes no material (GMMRegularization"
        ".min_samples_per_material is 5, min_material_share 2 %), so its colour was absorbed "
        "into a touched material's component with that material's small variance; on seeds "
        "0-29 (benchmarks/calibrate_sd.py) 1 / 2 / 3 / 5 tie on the never-touched materials "
        "(9 of 11 at 3x) and the MAE, 5 covers best (within-2-SD 0.826 against 0.823), 10 "
        "raises the median unexplored MAE 0.083 -> 0.119", "tuned")
    background_like_sd: float = param(
        0.4, "colour-model friction SD at or above which a point's colour is like no material "
        "the strokes taught (the mixture's background component predicts it: its friction SD "
        "is at least GMMRegularization.background_mu_sd 0.45, a learned material's at most "
        "0.37 on the tuning seeds' recorded strokes): such a point, where the spatial model "
        "learned nothing (a region no stroke explored whose variance the GP lowered by less "
        "than 5 %), gets at least unexplained_sd, as an unexplained colour class does, when "
        "its class counts as touched (a class that joins two colours: validation seeds 2010 "
        "and 2017 kept SD 0.49 there). Only the SD: also moving its friction towards "
        "prior_mu as the class floor does gave validation p90 unexplored MAE 0.210 -> 0.250. "
        "On the recorded strokes (benchmarks/diagnose_generalise.py caches) the SD alone "
        "leaves the tuning seeds as they were and the MAE everywhere, and brings 7 of 12 "
        "never-touched materials of the validation seeds to 3x the touched SD against 5", "tuned")
    readmit_reading_sd: float = param(
        0.15, "SD added (as reading_error_sd is) to the median reading of a region whose "
        "samples were re-admitted for a starved colour class (ASSOCIATION.readmit_starved), "
        "in proportion to their share: near a colour edge a sample may carry the other "
        "material's friction (seed 8's 0 mm variant read 0.09 on a 0.56 material); on the "
        "tuning seeds' recorded strokes 0 / 0.15 / 0.3 / 0.5 gave the same MAE, and seed 8 "
        "within 2 SD 0.981 with 0 against 0.984 from 0.15 up, the smallest that covers", "tuned")
    rehome_starved: bool = param(
        True, "give a starved colour class the set-aside samples of its colour that lie in a "
        "supervoxel of another class across the edge (friction_model.rehoming), when they "
        "read unlike every touched class: on, tuning seeds 0-29 median unexplored MAE "
        "0.074 -> 0.068 (3 objects better, none worse), validation 2000-2029 0.0727 -> "
        "0.062 (2 better, none worse); held out, run once, unchanged but 1023 0.010 -> 0.028 "
        "(benchmarks/results/generalise_rehome.json)", "tuned")
    rehome_distinct_mu: float = param(
        0.1, "friction by which such samples' median reading must differ from every "
        "touched class's median reading: closer, they may have been pressed on that "
        "material (the pad lags the recorded contact; tuning seed 8's 0.56 material read "
        "its 0.11 neighbour's 0.02-0.1); 0.1 and 0.2 alike on the tuning and validation "
        "seeds' recorded strokes", "tuned")
    rehome_chroma_tolerance: float = param(
        0.03, "chromaticity distance within which a set-aside sample's point has a starved "
        "class's colour: shading changes a material's brightness, not its chromaticity "
        "(tuning seed 10's shaded side face lay 0.30 in RGB from its class's median, 0.000 "
        "in chromaticity; 0.30 missed the edge jump 0.2, which the first version used); "
        "0.02 and 0.03 alike on the tuning and validation seeds' recorded strokes, the "
        "library's colour tolerance", "tuned")
    prior_mu: float = param(
        0.65, "friction of a material nothing is known about: the middle of the household "
        "range 0.1-1.2 (REFERENCES.md; the generator draws uniformly in it), the value that "
        "minimises the expected absolute error under a uniform prior", "physics")
    gate: float = param(
        3.0, "prior SDs beyond which a region's median sample is an association error (taken "
        "across an edge) and is left out")
    shrink_sparse: bool = param(
        True, "the 'nearest' mean spreads each touched region's median residual shrunk "
        "towards the colour model by its sampling reliability, v / (v + max(noise_sd^2, "
        "spread^2) / n) with v the region's prior variance s^2 + residual_sd^2: a region of "
        "one to four samples spread 0.6 apart otherwise lends its neighbours a raw +0.4 "
        "(seed 3); the reading error is shared by all of a class's regions, so it does not "
        "enter (shrinking by it too, the GP's own posterior at the observed regions, undid "
        "the correction of a colour the mixture never fitted: seed 2, 0.085 -> 0.205). "
        "Chosen on the tuning seeds' recorded strokes (benchmarks/diagnose_generalise.py "
        "caches): median unexplored MAE 0.0739 -> 0.0740, within 2 SD 0.959 -> 0.964, one "
        "object better by more than 0.005 (seed 3, 0.056 -> 0.033), one worse (seed 4, "
        "0.160 -> 0.167); validation seeds 2000-2029: 0.0874 -> 0.0834, 2 better, none "
        "worse", "tuned")
    nearest_power: int = param(
        8, "inverse-distance power of the 'nearest' mean: nearly the nearest touched region's "
        "value, since friction changes in steps")


@dataclass(frozen=True)
class ColourParams:
    """Colour classes: which regions one touch teaches about
    (:mod:`friction_model.color_classes`)."""

    chroma_tolerance: float = param(
        0.01, "largest chromaticity difference of two linked regions (at least noise_factor "
        "times the camera's chromaticity noise); tuned on seeds 0-29 over 0.03 (the "
        "library's) / 0.02 / 0.01 / 0.007 with mixed_chroma_sd at half of it: 0.01 gives 11 "
        "of 16 never-touched materials 3x the touched SD against 9 (neighbouring regions of "
        "one material differ by <= 0.005 in the simulated camera, the generator's "
        "similar-colour pairs by 0.007-0.055)", "tuned")
    brightness_ratio: float = param(1.25, "largest brightness ratio of two linked regions")
    mixed_chroma_sd: float = param(
        0.005, "chromaticity spread above which a region straddles an edge (at least "
        "noise_factor times the camera's noise): half of chroma_tolerance, tuned with it on "
        "seeds 0-29; a region of one material spreads ~0.001 in the simulated camera, one "
        "across a similar-colour edge 0.008-0.03", "tuned")
    mixed_log_brightness_sd: float = param(0.25, "log-brightness spread of an edge region")
    dim: float = param(0.2, "mean brightness below which a region's chromaticity is noise")
    noise_factor: float = param(
        3.0, "both chromaticity tolerances are at least this times the median chromaticity "
        "SD inside a region (the camera's colour noise): three SDs, so with 0.01 colour "
        "noise per channel (chromaticity SD ~0.009) they are the library's 0.03, and on the "
        "noiseless simulated camera (SD ~0.001) the tuned values govern", "physics")


@dataclass(frozen=True)
class PlannerParams:
    """The stroke planner on one face (:func:`friction_model.face_strokes.propose_stroke`,
    :func:`~friction_model.face_strokes.random_stroke`, and through them
    :func:`friction_model.stroke_planning.plan_stroke`).

    Every field is a setting a caller may change with :func:`dataclasses.replace`
    (``replace(PLANNER, length=(0.03, 0.08), reach=box)``); the planner checks them
    and names a bad one. Lengths in m, angles in degrees.
    """

    voxel_size: float = param(0.005, "m: a point stands for the area of its voxel (the "
                                  "supervoxels' voxel)")
    length: tuple = param((0.04, 0.15), "m: a 4 cm stroke crosses a band and some of each "
                                     "neighbour; the library's strokes are at most 15 cm")
    normal_k: int = param(16, "neighbours of the PCA normal")
    support_radius: float = param(0.004, "m: a line sample needs a surface point this close")
    layer_cell: float = param(0.005, "m: x-y cell of the outermost-layer test")
    layer_depth: float = param(0.003, "m: points this far below a cell's highest are behind it")
    axis_spread: float = param(10.0, "deg: spread of the candidate directions along the long "
                                  "axis")
    height_k: int = param(8, "top points averaged for the height under a line sample (depth "
                          "noise of 1-2 mm would look like steps)")
    max_jump: float = param(0.0035, "m: largest height step the force loop follows", "physics")
    max_range: float = param(0.006, "m: largest height range along a stroke", "physics")
    max_turn: float = param(20.0, "deg the face may turn between a stroke's ends: the robot "
                               "refuses 30", "physics")
    turn_window: float = param(0.01, "m at each end over which the end's slope is fitted")
    max_gap: float = param(0.03, "m: longest stretch with no point under the line (a thin blade "
                              "inside the table filter, a shiny face)")
    cover_dz: float = param(0.01, "m: a covered point lies this close in height to the line")
    near_best: float = param(0.05, "share of the score spread within which lines count as equal")
    full_color_length: float = param(0.04, "m a stroke runs over a colour to teach all it can")
    edge_mu: float = param(0.1, "friction difference of one colour's explored regions that is "
                             "an edge within that colour")
    end_trim: float = param(0.003, "m at the start and stop whose samples are transients",
                         "physics")
    min_color_length: float = param(0.008, "m a stroke must run over a colour to teach it (its "
                                        "samples survive the edge radius)")
    credit_kept_samples: bool = param(
        False, "credit a colour only over the stretches of a line whose samples the "
        "association would keep (the points under the line of that colour, none within "
        "ASSOCIATION.edge_radius of a colour edge). Off: on the tuning seeds' runs 5 of the "
        "49 colours strokes ran over kept fewer than SPATIAL.min_class_samples samples, 4 of "
        "them set aside near a colour edge (a top stroke along the edge of two colours, "
        "credited 5 cm of each, kept 1 of the 321 samples recorded over them; "
        "benchmarks/diagnose_class_samples.py), but with the test on the same 30 objects did "
        "worse: median unexplored MAE 0.084 -> 0.098, 5 objects better and 11 worse by "
        "0.005, never-touched materials 12 -> 14 (the finger's whole width instead of "
        "kept_sample_radius: 0.109, 6 better, 9 worse; "
        "benchmarks/results/class_samples_tuning.json). Measured again online with the "
        "later pipeline (benchmarks/results/generalise_credit_kept_rerun.json): tuning "
        "0.074 -> 0.065 but 6 better, 12 worse; validation 0.0727 -> 0.0755, p90 0.210 -> "
        "0.291, 4 better, 14 worse", "tuned")
    kept_sample_radius: float = param(
        0.002, "m from the line within which the points a sample may land on are tested "
        "for credit_kept_samples: about the point spacing of a merged capture; on the tuning "
        "seeds' runs (benchmarks/diagnose_class_samples.py) 2 mm took the credit from all 5 "
        "colours the strokes ran over that kept fewer than SPATIAL.min_class_samples samples "
        "and from 6 of the 44 that kept enough (3 mm: 7, the finger's whole width with one "
        "colour across it: 12)", "tuned")
    finger_radius: float = param(0.005, "m across the line that the finger touches", "physics")
    margin: float = param(0.008, "m the line must stay on the surface past each end")
    top_angle: float = param(30.0, "deg between a point's normal and up for a top surface")
    max_end_tilt: float | None = param(
        30.0, "deg the captured surface at a stroke's ends and midpoint (the plane fitted "
        "to the cloud over tilt_radius) may tilt from the face's up, the press, once the "
        "robot has refused a stroke; when no face takes such a stroke the plan is made "
        "without the test (stroke_planning.plan_stroke): it steers, never leaves an object "
        "with no stroke; None: never tested. Applied to every stroke it made 11 held-out "
        "objects worse and 4 better (generalise_nostroke_held_out.json). "
        "SIDE.max_press_tilt (40 deg, the most the robot follows) less the fitted plane's "
        "error: on the tuning seeds' captures (seeds 0-29, 2440 points 15-60 deg from up) "
        "it is within -10 / +11 deg of the model's normal for 90 % of them (8 mm; 6 and 10 "
        "mm the same), so an end 30 deg round in the cloud is at most about 40 in truth",
        "physics")
    tilt_radius: float = param(0.008, "m round a point over which the cloud's plane is "
                               "fitted for max_end_tilt: the fingertip's 5 mm half width and "
                               "depth noise of 2-3 mm (6 and 10 mm fit as well)", "physics")
    color_weight: float = param(0.5, "share of the score given to colour coverage")
    direction_diversity: float = param(0.5, "how strongly a stroke turns away from earlier ones "
                                         "while no edge within a colour is known")
    avoid_radius: float = param(0.03, "m round a refused stroke's ends no proposal may use")
    n_candidates: int = param(1024, "candidate lines drawn per proposal, before two rounds of "
                                 "local search vary the 32 best eight ways each")
    min_region_points: int = param(3, "covered points that make a region crossed (one or two "
                                   "are a stray point at the finger's edge)")
    revisit_weight: float = param(0.0, "in [0, 1]: the gain left in a region a stroke touched "
                                    "(0: touching it again teaches nothing)")
    teach_brushed: bool = param(
        True, "the colour term of a line's score counts every region of the colour classes "
        "it teaches, those a stroke touched or passed within finger_radius + 2 mm of too, "
        "without revisit_weight: teaching a colour on other surface informs them through the "
        "colour model, and a colour no sample explained keeps its prior variance wherever "
        "the finger passed. On a small object of few regions a first stroke passing next to "
        "the one region of a second colour left that colour no gain at all (tuning seed 24: "
        "class gain 1.8e-5 against 3.9e-4; 6 of the 60 tuning and validation objects have an "
        "unexplained colour mostly hidden so). Online with SPATIAL.shrink_sparse, against "
        "main without either: tuning seeds 0-29 median unexplored MAE 0.0739 -> 0.0740, p90 "
        "0.172 -> 0.177, within 2 SD 0.959 -> 0.964, 3 objects better and 2 worse (seed 24's "
        "second stroke now reaches the second colour, whose samples the association then "
        "sets aside); validation seeds 2000-2029 median 0.0874 -> 0.0675, p90 0.214 -> "
        "0.210, 9 better and 1 worse (2001 0.694 -> 0.289)", "tuned")
    informed_sd: float = param(
        0.2, "friction SD a region a stroke informs is expected to reach, when the explored "
        "regions are known worse (a first stroke that kept 3-5 samples leaves them at SD "
        "0.4-0.6, and informing a region would otherwise remove nothing anywhere, so the "
        "second stroke went back to the material already touched): the median predicted SD "
        "of the touched materials after the first stroke on the tuning seeds (0.20, seeds "
        "0-29, benchmarks/diagnose_strokes.py)", "tuned")
    focus_weight: float = param(4.0, ">= 0: extra weight of the variance near a focus point "
                                  "(1 + w exp(-d^2 / 2 r^2)), e.g. a planned grasp's contact")
    focus_radius: float = param(0.03, "m: the focus weight's spread, and how near a focus point "
                                   "a line must pass to be kept when any does")
    color_tolerance: float = param(ColourParams().chroma_tolerance,
                                "chromaticity difference within which regions are one colour "
                                "class (COLOUR.chroma_tolerance)")
    up: tuple | None = param(None, "unit normal (base frame) of the face to stroke; None: the "
                                "world's up (0, 0, 1) for one face, and for "
                                "stroke_planning.plan_stroke the top or else the side faces")
    reach: tuple | None = param(None, "m, [[xmin, ymin, zmin], [xmax, ymax, zmax]]: both ends "
                                   "must lie in this box; None: anywhere")


@dataclass(frozen=True)
class SideStrokeParams:
    """Strokes on side faces and curved objects (:mod:`friction_model.stroke_planning`,
    the robot loop ``robot_bridge.active_exploration``, ``robot_bridge.objects.strokes``).

    Heights are above the table (the base frame's z = 0 plane); the robot's base is
    at the origin.
    """

    min_side_height: float = param(
        0.02, "m: pitched, the fingertip's own rim is the lowest part of the arm, 7 mm above "
        "the table at 2 cm (an 8 cm mug at the rest point, pitch 20 deg)", "physics")
    level_hand_height: float = param(
        0.055, "m: below it the wrist (link 7, 4.4 cm round the flange axis) needs the hand "
        "pitched; hand-placed strokes prefer to stay above it", "physics")
    max_press_tilt: float = param(
        40.0, "deg the surface under a stroke may tilt from the press direction: uphill at "
        "tilt t a Coulomb ratio mu loads the finger sideways by tan(t + atan(mu)) times the "
        "press, 4x at 40 deg and mu 0.5, where the 20 N jam limit of a 5 N stroke stops it",
        "physics")
    side_angle: float = param(
        10.0, "deg a side face's normal may turn from the press: the robot refuses ends 30 "
        "deg apart and captured normals are off by a few degrees")
    side_avoid: float = param(0.01, "m round a refused side stroke's ends: a cup's side is a few "
                                 "cm high, the top's 3 cm would close it")
    side_margin: float = param(0.01, "m a side stroke keeps from the face's edges (a cup's rim); "
                               "also the wall the lowest floor (min_side_height) needs above "
                               "it for a level stroke on a short object (a vertical one needs "
                               "side_min_length)")
    side_min_length: float = param(0.025, "m: the shortest side stroke")
    side_offset: float = param(0.002, "m the ends are set outside the measured face: depth noise "
                                   "on a thin wall")
    side_turn: float = param(15.0, "deg the side faces tried turn from facing the base: further "
                                "round, a mug's glaze read 0.14 for 0.10")
    same_face: float = param(0.7, "cosine above which two face normals are one face (45 deg)")
    side_score_ratio: float = param(
        1.0, "after the first stroke a face's best proposal (a side face's, a short top "
        "stroke's) replaces the one kept before it in the order of preference when it "
        "removes more than this times that one's area-weighted variance (inf: the top always "
        "wins while a stroke fits there, the first round's rule); 1, a priori: the scores "
        "are the same quantity over the same estimate; kept after the tuning-seed study "
        "(seeds 0-29) against the first round's rule", "physics")
    fallback_score_ratio: float = param(
        2.0, "after the first stroke a fallback (a tier of faces and lengths the first-fit "
        "rule leaves untried once an earlier one fits: the side faces further round, the "
        "short top strokes) replaces the proposal kept when it removes more than this times "
        "its area-weighted variance; the material the first stroke left out is often "
        "reachable only there (benchmarks/diagnose_strokes.py, seeds 0-29), but such a "
        "stroke is pressed obliquely or is short and keeps fewer samples; chosen on the "
        "tuning seeds 0-29 among 1, 2 and 4: mean unexplored MAE after two strokes 0.165, "
        "0.160, 0.166 (inf, the first tier that fits only, the rule before: 0.168), objects "
        "with every material sampled 19, 18, 19 (15)", "tuned")
    retries: int = param(3, "proposals tried again when the robot refuses a stroke")
    short_length: float = param(0.025, "m: the shortest top stroke, tried when nothing longer "
                                    "fits (a 2.5 cm chord of a 6 cm bend leaves its ridge by "
                                    "1.3 mm)")
    shortest_length: float = param(
        0.02, "m: the last resort on a small curved object, a priori (not tuned; first set "
        "on held-out failures, kept because it follows from other constants): the usable "
        "samples of a stroke are its length less the two 3 mm end trims (PLANNER.end_trim), "
        "and to teach a colour they must cover PLANNER.min_color_length (8 mm), so 14 mm is "
        "the floor; 2 cm leaves 6 mm of that for the finger's placement error (depth noise "
        "2 mm, the 5 mm pad half width)", "physics")
    shortest_margin: float = param(0.005, "m margins of the shortest stroke: the fingertip's "
                                       "half width", "physics")
    short_search_candidates: int = param(
        16384, "lines drawn, each at exactly the short length, in the last search for a "
        "short top stroke when no face takes one otherwise; chosen on validation seeds "
        "2019 and 2091 (7 cm scanned ducks, whose head is the only top, 3 cm across): of "
        "random 2 cm lines on seed 2019's 1 in 4096 fits, so 16384 leaves about 4 after "
        "the first draw for the local search to start from", "tuned")
    wide_turns: tuple = param(
        (45.0, -45.0, 90.0, -90.0, 135.0, -135.0), "deg from facing the base of the side "
        "faces tried when none facing it fits, a priori (not tuned; first set on held-out "
        "failures): every 45 deg round the object's vertical axis, so that with the "
        "wide_side_angle band (+-20 deg) the faces tried cover the circle with gaps of 5 deg "
        "at most; 180 (the far side) is left out because the hand cannot press a face "
        "looking away from the arm; the arm's posture check refuses the others it cannot "
        "press, and the loop tries the next", "physics")
    wide_side_angle: float = param(
        20.0, "deg band of normals on those faces when side_angle's finds none, a priori "
        "(not tuned; first set on held-out failures): PLANNER.max_turn, the most the face "
        "may turn between a stroke's ends before the robot refuses it; a wider band would "
        "propose strokes the robot refuses, a narrower one leaves faces between the 45 deg "
        "steps of wide_turns untried", "physics")


FILTER = FilterParams()
SUPERVOXELS = SupervoxelParams()
MIXTURE = MixtureParams()
ASSOCIATION = AssociationParams()
SPATIAL = SpatialParams()
COLOUR = ColourParams()
PLANNER = PlannerParams()
SIDE = SideStrokeParams()


def groups() -> dict:
    """Return ``{group name: parameter instance}`` of every group of the estimator and the
    stroke planner, the mixture's regularisation included."""
    from .gmm import DEFAULT_REGULARIZATION

    return {"filter": FILTER, "supervoxels": SUPERVOXELS, "association": ASSOCIATION,
            "mixture": MIXTURE, "mixture_regularization": DEFAULT_REGULARIZATION,
            "spatial": SPATIAL, "colour": COLOUR, "planner": PLANNER, "side_strokes": SIDE}


def describe() -> list[dict]:
    """Return one ``{"group", "name", "value", "why", "chosen"}`` per parameter of
    :func:`groups`."""
    return describe_groups(groups())
