# SUMO towns (gp3_ros/world/towns.py) and background demand (gp3_ros/world/demand.py).
# Every key is documented in the dataclasses of gp3_ros/world/towns.py; the one-line docs are
# repeated here. Towns are built on first use into $GP3_CACHE/towns/<name>-<hash>/ (the hash
# covers the recipe, the build section and the SUMO version, so editing a recipe rebuilds it).

build:
  # netconvert options for every town. Junction radius 9 m (SUMO default 4): with the default,
  # right-turn lanes cut through the walking-area corners where SUMO parks waiting pedestrians,
  # and SUMO's own driver hit 2 of them in 12 town01 routes; with 9 m none in 44 routes.
  netconvert_common: ["--no-turnarounds.except-deadend", "--junctions.corner-detail", "5",
                      "--default.junctions.radius", "9"]
  # netconvert options where a town has urban road (sidewalks, crossings, walking areas)
  netconvert_urban: ["--sidewalks.guess", "--sidewalks.guess.max-speed", "13.9",
                     "--crossings.guess", "--walkingareas"]
  # netconvert options where a town has a highway (acceleration / deceleration lanes)
  netconvert_highway: ["--ramps.guess", "--ramps.ramp-length", "120"]
  # edges at least this fast (m/s) count as highway when counting ramps
  highway_min_speed: 21.9
  # time limit for one netgenerate / netconvert call in s
  timeout_s: 120.0
  # rebuild with a <prohibition> per pair of junction links that netconvert makes no foes
  # although their paths cross or pass within 2 m (neither of SUMO's drivers yields and SUMO's own
  # driver collides there; town03 has 12, the other towns none and are built once, unchanged)
  protect_links: true

demand:
  # NoCrash-style agents present at once on the reference town (CARLA Town01: regular 20/50,
  # dense 100/250). A town gets   vehicles    = round(N_veh * traffic_lane_km / reference_lane_km)
  #                               pedestrians = round(N_ped * sidewalk_km / reference_sidewalk_km)
  # capped by the per-km maxima below (at least 1 where the reference count is > 0 and the town
  # has the road / sidewalk). traffic_lane_km = sum of drivable lane lengths x min(1, 13.89 m/s /
  # lane speed): at the same time headway a lane twice as fast as 50 km/h holds half the vehicles.
  densities:
    empty: {vehicles: 0, pedestrians: 0}
    regular: {vehicles: 20, pedestrians: 50}
    dense: {vehicles: 100, pedestrians: 250}
  # traffic lane length (km) of the reference town: our town01 (Town01-size, all lanes 50 km/h)
  reference_lane_km: 4.496
  # sidewalk length (km) of the reference town: our town01
  reference_sidewalk_km: 4.496
  # cap on the vehicle target per traffic lane km (the calibration still backs off flows that jam)
  max_vehicles_per_lane_km: 40.0
  # cap on pedestrians per sidewalk km
  max_pedestrians_per_sidewalk_km: 120.0
  # last departure time of the generated demand in s (episode horizon)
  end_s: 3600.0
  # preferred minimum straight-line trip length in m (halved until trips can be drawn on small nets)
  min_trip_m: 250.0
  # randomTrips --fringe-factor (weight of trips from the edge of the net)
  fringe_factor: 1.0
  # SUMO vClass of the background vehicles
  vehicle_class: passenger
  # simulate the demand (SUMO binary) to measure how many agents it keeps present and rescale the
  # flow to the target
  calibrate: true
  # calibration: SUMO step length in s (the world uses 0.1; 0.2 gives the same counts within a few %
  # at half the cost, 1.0 overcounts dense highways by 25 %)
  calibration_step_s: 0.2
  # calibration: the least simulated time skipped before averaging, in s
  calibration_warmup_s: 300.0
  # calibration: mean trip times skipped before averaging (the flow's ramp-up)
  warmup_trip_times: 2.0
  # calibration: simulated time averaged over, in s
  calibration_window_s: 900.0
  # initial guess: real trip time / free-flow trip time for vehicles
  vehicle_delay_factor: 2.5
  # initial guess: mean walking speed in m/s
  pedestrian_speed: 1.2

# Background traffic on a user's network (`--net`, any size; docs/towns.md "User networks"):
# the same density rule and route files, generated in bounded time. The trips are drawn and
# routed once per network and density (one duarouter pass; a walk through an unsafe junction is
# cut to its safe part, not redrawn) and serve every demand variant (world.yaml
# demand_variants): a variant is a seeded choice among them, not another city-wide routing run.
user_demand:
  # routed trips drawn once per agent type besides the initial population, reused by the steady
  # flow (a calibration round then needs no new randomTrips / duarouter run)
  flow_pool: 300
  # simulated agent-seconds of all calibration runs together (a person counts 0.3 of a vehicle,
  # what each costs SUMO): people get half, vehicles (calibrated alone) the rest; a run is
  # shortened to fit and measured over the later half of its span when it cannot reach the
  # steady state (a run under 60 s measures nothing: the first guess stands). Deterministic,
  # unlike a wall-clock budget. 0 = no calibration.
  calibration_agent_s: 100000.0
  # longest walk (straight line, m) drawn for a person: people walk short distances, and routing
  # city-wide walks through every walking area took longer than 600 s for the 5,300 people of an
  # 8,000-edge network
  max_walk_m: 1000.0
  # longest trip (straight line, m) drawn for a background vehicle: city-wide trips on a large
  # network funnel through its few through routes (an 8,000-edge city's densest 10 % of lane-km
  # held 64 % of its vehicles, congested at regular); trips of a town's length spread the
  # traffic as on the towns [100.0, 1000000.0]
  max_trip_m: 1500.0

demand_region:
  # Background traffic bounded around the ego's routes on large networks: the demand is generated
  # and cached whole, but only agents within ego_radius_m of the ego's current and next route are
  # handed to SUMO (gp3_ros/world/bounded_demand.py); SUMO steps 200-odd agents, not a city's 9,000.
  # background agents are simulated only on edges within this distance (m) of the ego's current
  # and next route (about 18 s of driving at 50 km/h; the read radius is 60 m) [50.0, 100000.0]
  ego_radius_m: 250.0
  # networks with more vehicle edges than this get bounded demand; smaller ones (every shipped
  # town, every network the tests build) the whole demand as generated [0, 100000000]
  min_edges: 2000
  # the region covers the ego's routes only this far ahead of it (m), moving on as it drives (a
  # 4.6 km route held 700-800 vehicles in its region when covered whole) [100.0, 1000000.0]
  route_horizon_m: 1000.0
  # departures are handed to SUMO this many seconds ahead, for the region of the moment [1.0, 3600.0]
  feed_s: 30.0
  # SUMO's --max-depart-delay on such networks: an agent that cannot enter at its run's first edge
  # (a queue at the region's border) within this many seconds is dropped (SUMO retries a blocked
  # insertion every step: 6-15 pending vehicles cost 1.1 ms of a 7 ms step) [0.0, 3600.0]
  max_depart_delay_s: 10.0

# The town recipes, in listing order (`gp3 towns`). kind: urban | highway | mixed.
# urban: netgenerate network (generator grid|spider|rand, options '--key=value', speed m/s,
#   lanes per direction, offset [x, y] m, remove_roads 'A-B' (both directions), junction_mix
#   {node type: share of junctions with >= 3 arms} or empty for --tls.guess with
#   tls_guess_threshold (sum of incoming lane speeds, m/s; 40 puts lights on every 3- and 4-way
#   junction of a 50 km/h net)).
# highway: length_m, lanes per carriageway, speed, ramp_speed, median_m, interchanges (centres, m),
#   ramp_offset_m, ramp_depth_m, end_loops, connect_urban (interchange indices joined to the grid).
towns:
  town01:
    kind: urban
    description: "small urban grid with traffic lights at every junction, T-junctions (Town01-like)"
    seed: 1
    urban:
      generator: grid
      options: ["--grid.x-number=5", "--grid.y-number=4", "--grid.x-length=100",
                "--grid.y-length=110", "--grid.attach-length=0"]
      speed: 13.89
      lanes: 1
      remove_roads: ["B1-B2", "D1-D2", "C0-C1", "C2-C3"]
      tls_guess_threshold: 40.0
  town02:
    kind: urban
    description: "smaller dense urban grid with short blocks and traffic lights (Town02-like)"
    seed: 2
    urban:
      generator: grid
      options: ["--grid.x-number=4", "--grid.y-number=4", "--grid.x-length=70",
                "--grid.y-length=70", "--grid.attach-length=0"]
      speed: 11.11
      lanes: 1
      remove_roads: ["B1-C1"]
      tls_guess_threshold: 30.0
  town03:
    kind: urban
    description: "irregular urban town, 1-2 lanes, lights, all-way stops, stop signs and priority junctions (Town03/05-like)"
    seed: 7
    urban:
      generator: rand
      options: ["--rand.grid", "--rand.iterations=30", "--rand.min-distance=90",
                "--rand.max-distance=200", "--bidi-probability=1", "--random-lanenumber"]
      speed: 13.89
      lanes: 2
      junction_mix: {traffic_light: 0.3, allway_stop: 0.25, priority_stop: 0.25}
    # an all-red interval after each yellow: its irregular junctions have long turning lanes
    # (junction 72: 24.9 m) whose merge points lie in the other link's path; a car caught
    # inside by the light change waits there and the newly released link hits it (SUMO's own
    # driver did; test/test_sumo_merge_waiting_point.py). 4 s: a car crawling through at
    # 2.5 m/s clears the last 9 m (docs/world.md)
    netconvert: ["--tls.allred.time", "4"]
  town04:
    kind: mixed
    description: "a two-lane highway with two interchanges, one joined to an urban grid (Town04-like)"
    seed: 4
    urban:
      generator: grid
      options: ["--grid.x-number=4", "--grid.y-number=3", "--grid.x-length=100",
                "--grid.y-length=100", "--grid.attach-length=0"]
      speed: 13.89
      lanes: 1
      offset: [450.0, -420.0]
      tls_guess_threshold: 40.0
    highway:
      length_m: 1800.0
      lanes: 2
      speed: 27.78
      interchanges: [600.0, 1200.0]
      connect_urban: [0]
  town06:
    kind: highway
    description: "long four-lane highway with three interchanges of on/off ramps (Town06-like)"
    seed: 6
    highway:
      length_m: 3000.0
      lanes: 4
      speed: 30.56
      interchanges: [750.0, 1500.0, 2250.0]
