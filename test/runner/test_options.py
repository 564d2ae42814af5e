"""runner.options: parameter files merged as rclpy applies them, the nodes' declared names."""

from __future__ import annotations


def test_parameter_file_sections_reach_the_nodes_as_rclpy_applies_them(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # Wildcard sections ("/**/sim_node", "/*") reach a root-namespace node in rclpy, and the
    # runner's merge (its up-front checks, the recorded configuration) must see the values
    # the nodes run with. rclpy is the oracle here.
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    from vibrogyro_ros.runner.options import merged_parameters

    f = tmp_path / "wild.yaml"
    f.write_text(
        "/**:\n  ros__parameters:\n    a: 1.0\n    b: 1.0\n    c: 1.0\n    d: 1.0\n"
        "/**/sim_node:\n  ros__parameters:\n    b: 2.0\n"
        "/*:\n  ros__parameters:\n    c: 3.0\n"
        "sim_node:\n  ros__parameters:\n    d: 4.0\n"
        "/ns/sim_node:\n  ros__parameters:\n    a: 9.0\n"
        "estimator_node:\n  ros__parameters:\n    a: 8.0\n",
        encoding="utf-8",
    )
    ctx = Context()
    rclpy.init(context=ctx, args=["--ros-args", "--params-file", str(f)])
    try:
        node = Node("sim_node", context=ctx, automatically_declare_parameters_from_overrides=True)
        seen = {p.name: p.value for p in node.get_parameters(["a", "b", "c", "d"])}
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    assert seen == {"a": 1.0, "b": 2.0, "c": 3.0, "d": 4.0}
    got = merged_parameters([f], "sim_node")
    assert {k: got[k] for k in "abcd"} == seen


def test_an_empty_or_comment_only_parameter_file_sets_nothing(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # rclpy accepts such a file, so the runner does too
    from vibrogyro_ros.runner.options import merged_parameters

    for text in ("", "# only a comment\n"):
        f = tmp_path / "e.yaml"
        f.write_text(text, encoding="utf-8")
        assert merged_parameters([f], "sim_node") == {}


def test_declared_parameters_are_what_the_nodes_declare(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # The runner's table of each node's parameters, against the nodes themselves: rclpy
    # lists what a node really declared (its own built-ins included).
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from vibrogyro_ros.nodes.estimator_node import EstimatorNode
    from vibrogyro_ros.nodes.live_bridge import LiveBridge
    from vibrogyro_ros.nodes.profile_node import ProfileNode
    from vibrogyro_ros.nodes.recorder_node import RecorderNode
    from vibrogyro_ros.nodes.sim_node import SimNode
    from vibrogyro_ros.runner.options import declared_parameters

    ctx = Context()
    rclpy.init(context=ctx, args=[])
    seen = {}
    try:
        out = Parameter("output", value=str(tmp_path / "r.mcap"))
        port = Parameter("port", value=_free_port())
        for name, make in (
            ("estimator_node", lambda: EstimatorNode(context=ctx)),
            ("profile_node", lambda: ProfileNode(context=ctx)),
            ("recorder_node", lambda: RecorderNode(context=ctx, parameter_overrides=[out])),
            ("sim_node", lambda: SimNode(context=ctx)),
            ("live_bridge", lambda: LiveBridge(context=ctx, parameter_overrides=[port])),
        ):
            node = make()
            try:
                seen[name] = frozenset(node.list_parameters([], 0).names)
            finally:
                if isinstance(node, RecorderNode | LiveBridge):
                    node.close()
                node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    assert declared_parameters() == seen


def test_unapplied_parameters_name_what_no_node_takes() -> None:
    # ROS 2 drops an undeclared name silently: a misspelt omega_n must be named
    from vibrogyro_ros.mcap_io.runconfig import unapplied_parameters

    declared = {"sim_node": {"omega_n", "eps"}, "estimator_node": {"eps", "frame_id"}}
    mapping = {
        "/**": {"ros__parameters": {"omgea_n": 1.0, "eps": 0.1, "qos": {"depth": 5}}},
        "sim_node": {"ros__parameters": {"omega_n": 2.0, "frame_id": "x"}},
        "/**/estimator_node": {"ros__parameters": {"frame_id": "y"}},
        "profile_node": {"ros__parameters": {"amplitude": 1.0}},
    }
    assert unapplied_parameters(mapping, declared) == [
        "/**: 'omgea_n' is a parameter of none of sim_node, estimator_node",
        "/**: 'qos.depth' is a parameter of none of sim_node, estimator_node",
        "sim_node: 'frame_id' is a parameter of none of sim_node",
        "section 'profile_node' applies to none of the nodes (sim_node, estimator_node)",
    ]
    assert unapplied_parameters({"/**": {"ros__parameters": {"eps": 1.0}}}, declared) == []


def test_the_packages_own_parameter_files_set_only_declared_names() -> None:
    # every mode file and device preset, against the nodes of every mode it can run in
    from vibrogyro_ros.contract import MODES
    from vibrogyro_ros.mcap_io.runconfig import load_params_file
    from vibrogyro_ros.runner.options import CONFIG_DIR, RunOptions

    files = sorted(CONFIG_DIR.glob("*.yaml")) + sorted((CONFIG_DIR / "presets").glob("*.yaml"))
    assert len(files) >= 7
    for f in files:
        modes = [m for m in MODES if f.stem == m] or list(MODES)
        mode_of_file = load_params_file(f).get("/**", {}).get("ros__parameters", {}).get("mode")
        if mode_of_file in MODES:
            modes = [mode_of_file]
        for mode in modes:
            opts = RunOptions(mode=mode, params_file=str(f), out="x.mcap")
            assert opts.unapplied_parameters() == [], (f.name, mode)


def test_the_estimator_starts_from_the_rate_the_simulation_starts_at(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # eq. (22)'s h0 needs Ωz(0): with omega_z0 = 0 a profile starting at 1 rad/s is
    # estimated with a lasting bias. The runner gives the estimator the run's Ωz(0),
    # unless a file sets omega_z0 (and records it, so a replay starts the same way).
    import numpy as np

    from vibrogyro_ros.core.config import EstimatorNodeConfig, sim_config_from_parameters
    from vibrogyro_ros.core.estimator_stream import EstimatorCore
    from vibrogyro_ros.core.sim_stream import SimCore
    from vibrogyro_ros.runner.options import RunOptions

    f = tmp_path / "offset.yaml"
    f.write_text("/**:\n  ros__parameters:\n    offset: 1.0\n    duration: 0.3\n", "utf-8")
    opts = RunOptions(mode="rate", params_file=str(f))
    assert opts.initial_rate() == 1.0  # sine: offset + amplitude sin(0)
    assert opts.node_overrides("estimator_node")["omega_z0"] == 1.0
    assert opts.node_parameters("estimator_node")["omega_z0"] == 1.0  # what run_config records
    fixed = tmp_path / "fixed.yaml"
    fixed.write_text("/**:\n  ros__parameters:\n    offset: 1.0\n    omega_z0: 0.25\n", "utf-8")
    assert "omega_z0" not in RunOptions(mode="rate", params_file=str(fixed)).node_overrides(
        "estimator_node"
    )
    assert RunOptions(mode="identify").initial_rate() == 0.0

    sim_v = opts.node_parameters("sim_node")
    sim_cfg = sim_config_from_parameters({**sim_v, "rate_source": "parameter", "omega_z": 1.0})
    blocks = []
    core = SimCore(config=sim_cfg)
    while (b := core.next_block()) is not None:
        blocks.append(np.column_stack((b.t, b.state, b.force)))
    for w0, ok in ((1.0, True), (0.0, False)):
        est = EstimatorCore(config=EstimatorNodeConfig(omega_z0=w0))
        rates = np.concatenate([est.feed(r).estimates.rate for r in blocks])
        assert (np.max(np.abs(rates - 1.0)) < 1e-6) == ok, w0


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
