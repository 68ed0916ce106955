"""Campaigns: flight-envelope sweeps, gain scheduling and Monte Carlo robustness on Dask.

A campaign flies one or more controllers over a set of flight points under drawn uncertainty,
one JSBSim run per task on a Dask ``distributed`` cluster (a ``LocalCluster`` by default,
``--scheduler tcp://host:port`` for an existing one; the same code either way)::

    flightsmc campaign run scenarios/f16_campaign.toml [--workers N] [--runs K] [--scheduler ADDR]
                           [--record [--rrd-url URL]] [--no-retry-failed] -o results/
    flightsmc campaign summary results/
    flightsmc campaign rerun scenarios/f16_campaign.toml RUN_ID [--record] -o rerun/

Campaign file (TOML; every table and key is checked, an unknown key is an error)::

    [campaign]
    name = "f16_longitudinal_mc"    # a plain name (letters, digits, _ . + -), never a path
    scenario = "f16_longitudinal"   # optional: SPEC of the catalogue's scenarios/<name>.py (a name, not a file)
    aircraft = "f16"                # \\ catalogue names, required unless the scenario gives them
    channel = "longitudinal_att"    # /
    master_seed = 20240601          # required, integer >= 0
    runs = 200                      # number of runs, at most 10^7 (--runs K takes the first K)
    record = false                  # one .rrd per run in DIR/rrd/ (also --record)
    time_limit_s = 600.0            # a run longer than this is stopped: a failed row saying so

    [flight]                        # all optional when a scenario is named
    points = ["mach=0.30,alt_ft=5000", "mach=0.45,alt_ft=10000"]   # or grid = "mach=0.3:0.6:4,alt_ft=5000"
    duration_s = 60.0
    controller_hz = 60.0            # a whole number of JSBSim frames (default: the scenario's, else 60)
    free_axes = false               # true: the inputs the design does not fly stay at trim (default: held, flight.axes)
    controller = "python"           # or "jsbsim-xml": the law exported as a JSBSim <system> (methods that export)
    tracked = ["theta", "V"]
    commands = [{ output = "theta", kind = "doublet", amplitude = 0.05, start_s = 2.0, width_s = 3.0 }]
    turbulence = { kind = "dryden", severity = 3, windspeed_20ft_fps = 15.0 }   # or false
    properties = { }                # fixed JSBSim property writes after trim (every run)

    [design]                        # defaults of every controller
    method = "auto"
    options = { region = "re_max=-1,abs_max=10" }
    point = "mach=0.30,alt_ft=5000" # design point of the default controller

    [controllers.single]            # optional; default: one controller "design" at [design].point
    design_point = "mach=0.30,alt_ft=5000"      # or design_file = "design.json" (relative to this file)
    [controllers.scheduled]         # a gain schedule (flightsmc.schedule)
    schedule = ["mach=0.30,alt_ft=5000", "mach=0.50,alt_ft=15000"]
    variable = "mach"               # or qbar_psf, vt_fps, ...
    mode = "interpolate"            # or nearest
    [controllers.baseline]          # no design_point/file/schedule: designed at [design].point
    method = "lqg"                  # any method of flightsmc.methods (default [design].method); the
                                    # [design].options it takes (the lqg/lqi baselines keep their own
                                    # Bryson weights); options = {...} replaces them

    [uncertainty]                   # a value is a number (fixed), { uniform = [lo, hi] } or { normal = [mean, sd] }
    mass_delta_lbs = { uniform = [-1500.0, 1500.0] }  # weight change (through the fuel on board)
    cg_shift_in = { uniform = [-3.0, 3.0] }           # CG moved along x (through point mass 0)
    scale = { "metrics/Sw-sqft" = { uniform = [0.9, 1.1] } }        # property *= factor
    offset = { "metrics/aero-rp-x-in" = { uniform = [-2.0, 2.0] } } # property += delta
    actuator_tau_s = { elevator = { uniform = [0.02, 0.06] } }
    actuator_gain = { elevator = { uniform = [0.5, 1.2] } }   # effectiveness > 0, unknown to the controller:
                                                              # JSBSim gets u0 + g (u - u0) (not with jsbsim-xml)
    sensor_noise = { q = 0.0005 }
    sensor_bias = { theta = { normal = [0.0, 0.002] } }
    turbulence_seed = true          # a drawn turbulence seed per draw (false: atmosphere/randomseed 0)

    [metrics]
    tracking_scale = { theta = 0.05, V = 10.0 }   # default: the largest command amplitude per output
    reference = "flight_point"      # the ideal model tracked: of the flown point (default) or "design"

    [faults]                        # TEST ONLY: deliberately broken runs, by run_id
    raise = [3]                     # the run raises RuntimeError
    exit = [5]                      # the run calls os._exit: its worker process dies (KilledWorker)
    bad_property = [6]              # the run writes an unknown JSBSim property (AircraftError)
    hang = [7]                      # the run never ends (stopped by time_limit_s)

Runs and seeds. With ``nc`` controllers and ``np`` flight points, run ``i`` flies controller
``i % nc`` at point ``(i // nc) % np`` with uncertainty draw ``j = i // (nc·np)``. Its ``seed`` is
``SeedSequence([master_seed, j])`` reduced to 31 bits: it depends only on the master seed and
``i``, so any row can be re-run alone (``campaign rerun``). A draw is common to every controller
and flight point (common random numbers: the scheduled/single comparison is paired). Each drawn
quantity has its own stream ``SeedSequence([seed, crc32(name)])``, so adding a quantity to the
file leaves the others' draws unchanged; the turbulence seed (``atmosphere/randomseed``) and the
sensor-noise seed come from streams of their own.

Every design is made at the rate it is flown (``controller_hz`` of a method that takes one: the
runner holds each command for a whole number of JSBSim frames), as the scenarios do. The summary
puts the controllers side by side per flight point and says which is better where; its pictures
are drawn with matplotlib and the per-run metrics are also written as a Rerun recording,
``campaign.rrd`` (:mod:`~flightsmc.campaign.summary`).

The package, one concept a module, in the order of the data flow:

- :mod:`~flightsmc.campaign.definition`: the campaign's data model, its seeds and the file reader;
- :mod:`~flightsmc.campaign.preparation`: trims, designs and references, made once per output folder;
- :mod:`~flightsmc.campaign.worker`: one run on a worker (uncertainty applied to JSBSim, the flight,
  its row); :mod:`~flightsmc.campaign.faults`: the test-only fault injection it obeys;
- :mod:`~flightsmc.campaign.results`: the results file, ``results.jsonl``;
- :mod:`~flightsmc.campaign.runner`: the Dask runner (lock, bounded submission, infrastructure faults, resume);
- :mod:`~flightsmc.campaign.summary` and :mod:`~flightsmc.campaign.figures`: the summary and its pictures.

The command line, ``flightsmc campaign run|summary|rerun``, is :mod:`flightsmc.cli.campaign`.
"""

from __future__ import annotations

from .definition import (
    CONTROLLERS,
    MAX_DURATION_S,
    MAX_RUNS,
    REFERENCES,
    SCENARIO_DIR,
    TIME_LIMIT_S,
    Campaign,
    ControllerSpec,
    Distribution,
    Uncertainty,
    derive_seed,
    load_campaign,
)
from .preparation import load_reference, prepare_campaign, reference_model
from .results import RESULTS, iter_results, read_results
from .runner import EXIT_UNFINISHED, INFRA_RETRIES, CampaignResult, check_scheduler_address, run_campaign
from .summary import compare, format_summary, summarise, write_summary
from .worker import RunTimeLimitError, execute_run, flat_metrics, fly_task, run_remote, task_for

__all__ = [
    "Distribution",
    "Uncertainty",
    "ControllerSpec",
    "Campaign",
    "load_campaign",
    "derive_seed",
    "prepare_campaign",
    "task_for",
    "execute_run",
    "run_remote",
    "fly_task",
    "flat_metrics",
    "RunTimeLimitError",
    "reference_model",
    "load_reference",
    "run_campaign",
    "CampaignResult",
    "check_scheduler_address",
    "read_results",
    "iter_results",
    "summarise",
    "format_summary",
    "write_summary",
    "compare",
    "RESULTS",
    "MAX_RUNS",
    "MAX_DURATION_S",
    "TIME_LIMIT_S",
    "INFRA_RETRIES",
    "EXIT_UNFINISHED",
    "REFERENCES",
    "CONTROLLERS",
    "SCENARIO_DIR",
]
