# Parameters of the gp3_ros nodes (gp3_ros/nodes/settings.py; topics in msg_docs/topics.md).
# A ROS 2 parameter file: `<exe> --ros-args --params-file config/nodes.yaml` works as it is,
# and every key is optional in a user file (missing keys keep these defaults). The nodes
# validate the values they end up with at start: a bad one is a one-line error, exit code 2.
# the simulator bridge
sim_bridge_node:
  ros__parameters:
    town: town01  # town to drive (see `gp3 towns`); ignored when net is set
    net: ""  # a SUMO .net.xml to drive instead of a town
    density: regular  # background traffic: empty, regular or dense
    seed: 0  # first episode seed (episode k uses seed + k)
    routes: 0  # stop after this many finished routes (0: never)
    max_steps: 0  # stop after this many steps in all (0: never)
    mode: lockstep  # lockstep: the world advances when the command for the current step has arrived (reproducible); realtime: rate_hz wall clock with the latest command
    rate_hz: 10.0  # step rate in realtime mode (Hz)
    command_timeout_s: 60.0  # lockstep: give up (exit 1) when the command for a step has not come within this time (s)
    startup_timeout_s: 120.0  # give up when the awaited matches and publishers have not come within this time (s)
    await_matched: [/gp3/ego/state=3, /gp3/perception/objects=2, /gp3/bev/context_past=1]  # topic=count: before it takes any input, wait until this node's publisher of each topic has matched that many subscriptions, so that every node downstream, the recorder included, gets its first message (a match is what DDS delivers to; a subscription in the graph may not be matched yet)
    await_publishers: [/gp3/control/command=1, /gp3/prediction/trajectories=1, /gp3/bev/future=1]  # topic=count: start the world only when, besides, each of these topics has that many publishers in the graph (the whole stack is up)
    startup_settle_s: 2.0  # wait this long after everything is up before the first step, so that the subscriptions' side of every match completes too (s)
    world_config: ""  # world.yaml overrides (empty: the shipped config/world.yaml)
    observation_config: ""  # observation.yaml the policy was trained with (empty: the shipped config/observation.yaml)
    routes_out: ""  # write the finished routes and the step latencies to this JSON file, rewritten atomically after every route (empty: none)
    publish_viz: true  # publish the object markers for viewers
    clock_out: ""  # keep the current stamp and step count in this file, rewritten in place every step, for the launcher's reports of node exits (empty: none)
    nice: 0  # launcher: the niceness the node runs at (0-19; higher yields the CPU to the nodes on the command's critical path)
    realtime_priority: 10  # SCHED_FIFO priority of the node's threads (1-99; 0: the normal scheduler, with nice): the command's critical path then never waits for a core behind other work; where the system refuses it (no CAP_SYS_NICE / rtprio limit) the node says so and runs normally
# tracked objects -> predictions
trajectory_prediction_node:
  ros__parameters:
    predictor: graph  # graph: the shipped learned models; cv: constant velocity; none: predict nobody (O_f stays empty)
    observation_config: ""  # observation.yaml (prediction range, history, cadence; empty: shipped)
    torch_threads: 1  # torch intra-op threads of the learned predictor
    publish_viz: true  # publish the predicted paths as markers
    respawn: true  # launcher: start the node again when it exits while the run goes on (launch_ros respawn)
    respawn_delay: 1.0  # launcher: seconds between the exit and the new start (launch_ros respawn_delay)
    await_matched: []  # topic=count: before it takes any input, wait until this node's publisher of each topic has matched that many subscriptions, so that every node downstream, the recorder included, gets its first message (a match is what DDS delivers to; a subscription in the graph may not be matched yet)
    await_timeout_s: 120.0  # stop waiting for the await_matched subscriptions after this long and run on, saying which are missing (s)
    nice: 0  # launcher: the niceness the node runs at (0-19; higher yields the CPU to the nodes on the command's critical path)
    realtime_priority: 10  # SCHED_FIFO priority of the node's threads (1-99; 0: the normal scheduler, with nice): the command's critical path then never waits for a core behind other work; where the system refuses it (no CAP_SYS_NICE / rtprio limit) the node says so and runs normally
# predictions + ego -> O_f layers
future_mask_node:
  ros__parameters:
    observation_config: ""  # observation.yaml (crop, O_f, cadence; empty: shipped)
    match: exact  # exact: O_f of step t waits for the prediction of its cadence step (lockstep, bit for bit the offline O_f); latest: the newest prediction at or before t (realtime)
    publish_viz: true  # publish the O_f maximum as an OccupancyGrid
    respawn: true  # launcher: start the node again when it exits while the run goes on (launch_ros respawn)
    respawn_delay: 1.0  # launcher: seconds between the exit and the new start (launch_ros respawn_delay)
    await_matched: []  # topic=count: before it takes any input, wait until this node's publisher of each topic has matched that many subscriptions, so that every node downstream, the recorder included, gets its first message (a match is what DDS delivers to; a subscription in the graph may not be matched yet)
    await_timeout_s: 120.0  # stop waiting for the await_matched subscriptions after this long and run on, saying which are missing (s)
    nice: 0  # launcher: the niceness the node runs at (0-19; higher yields the CPU to the nodes on the command's critical path)
    realtime_priority: 10  # SCHED_FIFO priority of the node's threads (1-99; 0: the normal scheduler, with nice): the command's critical path then never waits for a core behind other work; where the system refuses it (no CAP_SYS_NICE / rtprio limit) the node says so and runs normally
# layers + ego -> command
planner_node:
  ros__parameters:
    policy: gp3  # shipped policy name (gp3, gp3-no-prediction, gp3-cv, imitation) or a policy checkpoint path
    observation_config: ""  # observation.yaml the inputs are made with, checked against the policy's (empty: the policy's own)
    input_timeout_s: 1.0  # watchdog: an ego state or layers message older than this (or missing for a pending step) -> safe stop (s)
    prediction_wait_s: 0.3  # wait this long for O_f of a step before the fallback (s); must be below input_timeout_s
    prediction_fallback: true  # missing O_f -> constant-velocity O_f from the tracked objects (said on /diagnostics); false: safe stop
    watchdog_hz: 20.0  # watchdog check rate (Hz)
    torch_threads: 1  # torch intra-op threads of the policy
    publish_viz: true  # publish the BEV colour composite
    viz_every_steps: 10  # publish the composite every this many steps (it costs about as much as the policy's forward pass)
    respawn: false  # launcher: start the node again when it exits while the run goes on (launch_ros respawn)
    respawn_delay: 1.0  # launcher: seconds between the exit and the new start (launch_ros respawn_delay)
    await_matched: []  # topic=count: before it takes any input, wait until this node's publisher of each topic has matched that many subscriptions, so that every node downstream, the recorder included, gets its first message (a match is what DDS delivers to; a subscription in the graph may not be matched yet)
    await_timeout_s: 120.0  # stop waiting for the await_matched subscriptions after this long and run on, saying which are missing (s)
    nice: 0  # launcher: the niceness the node runs at (0-19; higher yields the CPU to the nodes on the command's critical path)
    realtime_priority: 10  # SCHED_FIFO priority of the node's threads (1-99; 0: the normal scheduler, with nice): the command's critical path then never waits for a core behind other work; where the system refuses it (no CAP_SYS_NICE / rtprio limit) the node says so and runs normally
# topics -> MCAP
recorder_node:
  ros__parameters:
    output: gp3_stack.mcap  # a .mcap file, or a rosbag2 bag directory (any other path; split by max_bag_size / max_bag_duration)
    topics: ["*"]  # regular expressions of the contract topics to record, matched against the whole name ('*': every topic; ros2 bag -e)
    exclude: ""  # a regular expression of topics not to record, matched against the whole name (ros2 bag -x; empty: none)
    compression: zstd  # chunk compression (zstd, lz4 or none)
    max_bag_size: 0  # split a bag directory into a new file at this size (bytes, 0: never)
    max_bag_duration: 0.0  # split a bag directory into a new file when a file spans this long (s, 0: never)
    flush_interval_s: 1.0  # end a chunk at least this often: a killed recorder leaves a file readable up to the last flush (s)
    chunk_size_kb: 1024  # end a chunk when it reaches this size (KiB)
    respawn: true  # launcher: start the node again when it exits while the run goes on (launch_ros respawn)
    respawn_delay: 1.0  # launcher: seconds between the exit and the new start (launch_ros respawn_delay)
    await_matched: []  # topic=count: before it takes any input, wait until this node's publisher of each topic has matched that many subscriptions, so that every node downstream, the recorder included, gets its first message (a match is what DDS delivers to; a subscription in the graph may not be matched yet)
    await_timeout_s: 120.0  # stop waiting for the await_matched subscriptions after this long and run on, saying which are missing (s)
    nice: 10  # launcher: the niceness the node runs at (0-19; higher yields the CPU to the nodes on the command's critical path)
    realtime_priority: 1  # SCHED_FIFO priority of the node's threads (1-99; 0: the normal scheduler, with nice): the command's critical path then never waits for a core behind other work; where the system refuses it (no CAP_SYS_NICE / rtprio limit) the node says so and runs normally
