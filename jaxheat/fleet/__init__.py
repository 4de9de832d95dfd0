"""Fleets: many homes' tanks behind one feeder, stepped together, day after day.

    fleet = make_fleet(100_000, seed=0)                        # homes, tanks and draws
    signals = fleet_signals(fleet, days=1, limit_w=150e6,     # a feeder limit (W) ...
                            events=[Event("shed", 17.0, 2.0)])  # ... and CTA-2045-style events
    run = run_fleet(fleet, Coordinated(), signals, days=1)
    run.load_w        # [S] the fleet's load at every step, W
    run.summary()     # peak, energy, cold litres per home and day, ...

**Homes.** Home ``i`` (its global index, so a fleet split over processes is the same
fleet) draws its tank from a home-tank distribution with a counter-based hash of
``(seed, i)``: volume 80-300 L, h*A 1-4 W/K, element 1.5-4.5 kW in 100 W steps, starting
at 55-60 degC (inside the thermostat's deadband, so they do not all start heating at once), continuing days of ``dt_s`` (default 120 s). Its draws come from a bank of
days (default: the 150 VDI 4655 days), one row per (home, day) by the same hash, shifted
by up to ``shift_minutes`` (+-30 min) and scaled by ``volume_scale`` (0.7-1.3) per home:
no ``N x steps`` array is ever built, so a million homes' draws cost one gather per step.
Days follow each other with the tank's state carried (one continuing task).

**Load.** The fleet's load at a step is the sum of the homes' element powers where the
element is on, in integer units of :data:`UNIT_W` (10 W; every element is a whole number
of them). Integer sums are the same in any order, so blocks, processes and the
coordinator's decisions all see the same total, bit for bit.

**Signals** (:class:`FleetSignals`): a feeder limit per step and events per group of
homes, each ``Event(kind, start_h, duration_h, group)`` with ``kind`` one of
:data:`EVENT_KINDS`. The homes' response to them is the controllers' (below).

**Controllers** act on the whole fleet at once, ``act(params, state, now) -> actions``:

* :class:`Thermostats`: every home's own thermostat (setpoint 60 degC, 5 K deadband),
  deaf to events: the baseline.
* :class:`EventResponse`: a CTA-2045 device's response, per home (offsets below).
* :class:`Coordinated`: the homes' requests (from ``inner``, an EventResponse by
  default) projected at every step onto the feeder limit by a priority rule: the
  emptiest tanks (lowest state of charge) first. The limit holds at every step.

Event responses (:class:`EventResponse`). CTA-2045 names the commands; what a device does
on them is the maker's. We take: *shed*: the element is locked out while the tank is at
or above ``t_min_c`` (45 degC), and heats it back to ``t_min_c + 2 K`` below that (our
comfort floor); *load up* ("basic load add"): the setpoint stays and the deadband closes
to 1 K, so the tank tops off (as EnergyPlus issue 11397, NREL, describes the command);
*advanced load up* ("advanced load add", for tanks with a tempering valve): the setpoint
rises by 10 K (capped 1 K below the cut-out), deadband 1 K.

Independent controllers run in cache-sized blocks of homes (:mod:`jaxheat.episode.loop`);
coupled ones (a coordinator) see the whole fleet at every step and cannot be blocked.

The wing's modules: :mod:`~jaxheat.fleet.homes` (homes, tanks, draws),
:mod:`~jaxheat.fleet.signals` (limit, events, prices), :mod:`~jaxheat.fleet.controllers`,
:mod:`~jaxheat.fleet.registry` (the controllers by name, the shadow price),
:mod:`~jaxheat.fleet.run` (state, step, the run on one process or several),
:mod:`~jaxheat.fleet.bound` (the cold litres no controller avoids) and
:mod:`~jaxheat.fleet.reference` (a NumPy reference for parity).
"""
