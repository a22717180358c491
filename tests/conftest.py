"""Shared fixtures (the common env constructions) and the slow-test list of the fast lane.

Fast lane: ``pytest -m "not slow"`` (under a minute on an idle 2-core machine); CI runs everything.
A test is marked slow either with ``@pytest.mark.slow`` in its file or by its node id in
:data:`SLOW` below (one list, so marking does not touch the test files).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest

import nfair_env

#: The test functions that took most of the suite's time (all their parametrisations together, and the
#: module fixtures only they use; measured with ``pytest -m "not slow" -n 0 --durations=200`` on the
#: 2-core machine), by node id without parameters: every parametrisation of a listed test is slow. The
#: fast lane keeps the rest, about 45 s of CPU time (CONTRIBUTING.md, "Tests").
SLOW: frozenset[str] = frozenset(
    {
        "tests/test_aircraft.py::test_derived_limits_match_openap",
        "tests/test_aircraft.py::test_speed_envelope_is_continuous_at_the_crossover",
        "tests/test_bad_inputs.py::test_huge_circle_fails_fast",
        "tests/test_cli.py::test_evaluate_and_scoreboard",
        "tests/test_cli.py::test_user_errors_are_one_line_and_exit_2",
        "tests/test_crash_safety.py::test_kill_after_zip_before_sidecar",
        "tests/test_crash_safety.py::test_kill_before_zip_rename_leaves_no_checkpoint",
        "tests/test_crash_safety.py::test_kill_between_final_model_and_sidecar_then_evaluate_and_select",
        "tests/test_crash_safety.py::test_sac_kill_between_replay_buffer_and_checkpoint",
        "tests/test_crash_safety.py::test_sac_resume_keeps_its_replay_buffer",
        "tests/test_crash_safety.py::test_sigterm_saves_like_ctrl_c_and_counts_only_trained_steps",
        "tests/test_density_sweep.py::test_cli_writes_every_file",
        "tests/test_density_sweep.py::test_keep_flights_and_direct_added",
        "tests/test_density_sweep.py::test_resume_skips_finished_runs",
        "tests/test_density_sweep.py::test_same_demand_for_every_policy",
        "tests/test_docs_snippets.py::test_snippets_run",
        "tests/test_dynamics.py::test_arc_matches_fine_euler",
        "tests/test_env.py::test_check_env_every_scenario",
        "tests/test_env.py::test_check_env_with_substeps_and_no_neighbours",
        "tests/test_env.py::test_limits_hold_for_thousands_of_random_steps",
        "tests/test_env_ecosystem.py::test_pettingzoo_render_test",
        "tests/test_env_ecosystem.py::test_pettingzoo_test_set",
        "tests/test_evaluate.py::test_batch_of_one_copy_is_bit_identical_for_mvp",
        "tests/test_evaluate.py::test_batched_direct_is_bit_identical_to_sequential",
        "tests/test_evaluate.py::test_batched_mvp_matches_sequential",
        "tests/test_evaluate.py::test_batched_registry_policies_are_bit_identical",
        "tests/test_evaluate.py::test_evaluate_scenario_path_batched",
        "tests/test_evaluate.py::test_suite_results_format_and_loaders",
        "tests/test_flow_views.py::test_pettingzoo_test_set_on_flows",
        "tests/test_flow_views.py::test_sb3_vec_env_runs_flows_and_ppo_learns",
        "tests/test_flow_views.py::test_sequential_evaluator_equals_batched_on_flows",
        "tests/test_flows.py::test_every_policy_meets_the_same_flights",
        "tests/test_flows.py::test_isotropic_lines_hold_the_density",
        "tests/test_flows.py::test_warmup_and_logging_area_gate_the_counts",
        "tests/test_hypothesis.py::test_random_config_valid_or_a_field_error",
        "tests/test_hypothesis.py::test_random_documents_valid_or_a_field_error",
        "tests/test_hypothesis.py::test_random_family_options_valid_or_a_field_error",
        "tests/test_hypothesis.py::test_random_file_contents",
        "tests/test_hypothesis.py::test_round_trip_of_accepted_documents",
        "tests/test_model_security.py::test_cli_refuses_a_foreign_zip_unless_trusted",
        "tests/test_model_security.py::test_committed_model_loads_safely_and_acts_like_sb3_load",
        "tests/test_model_security.py::test_results_record_the_model_hash",
        "tests/test_mvp.py::test_evaluate_encounters_and_atc5",
        "tests/test_mvp.py::test_route_factor_bounded_on_random_atc",
        "tests/test_mvp_per_aircraft.py::test_constant_lookahead_is_the_plain_resolver",
        "tests/test_mvp_per_aircraft.py::test_constant_three_d_mask_is_the_method",
        "tests/test_nf_aircraft.py::test_seed_10002_aircraft_0_arrives",
        "tests/test_nf_batched.py::test_batched_nf_equals_single_along_a_trajectory",
        "tests/test_nf_batched.py::test_batched_nf_on_the_vector_env_equals_single_envs",
        "tests/test_nf_batched.py::test_per_aircraft_sensing_radius_is_each_aircrafts_own",
        "tests/test_nf_controller.py::test_direct_policy_flies_to_goal",
        "tests/test_nf_controller.py::test_head_on_same_altitude_separate_and_arrive",
        "tests/test_nf_controller.py::test_paper5_converges_without_collision",
        "tests/test_nf_controller.py::test_vertical_conflict_resolved_and_slopes_limited",
        "tests/test_ownship.py::test_check_env_passes_without_warnings",
        "tests/test_ownship.py::test_module_prefix_imports_nfair_env",
        "tests/test_ownship.py::test_sb3_ppo_trains_a_few_hundred_steps",
        "tests/test_ownship.py::test_traffic_that_sees_the_ownship_avoids_it",
        "tests/test_render.py::test_frame_after_reset_and_other_scenarios",
        "tests/test_render.py::test_frame_cache_is_per_env_and_weak",
        "tests/test_render.py::test_human_mode_under_agg_does_not_crash",
        "tests/test_render.py::test_loss_of_separation_is_highlighted_red",
        "tests/test_render.py::test_plot_episode_into_directory_with_finished_aircraft",
        "tests/test_render.py::test_plot_episode_writes_three_pngs",
        "tests/test_render.py::test_plotted_paths_cover_the_flown_distance",
        "tests/test_render.py::test_rgb_array_frame_follows_render_size",
        "tests/test_render.py::test_rgb_array_frame_shape_dtype_and_changes",
        "tests/test_replay.py::test_cli_replay_writes_mvp_overlay",
        "tests/test_replay.py::test_click_shows_the_aircraft",
        "tests/test_replay.py::test_flow_replay_follows_flights",
        "tests/test_replay.py::test_los_pair_is_drawn_red",
        "tests/test_replay.py::test_nf_overlay_is_a_unit_direction",
        "tests/test_replay.py::test_page_loads_without_console_errors",
        "tests/test_replay.py::test_positions_round_trip_within_quantisation",
        "tests/test_replay.py::test_screenshot",
        "tests/test_replay.py::test_slider_moves_aircraft_to_the_recorded_positions",
        "tests/test_reproduce.py::test_claims_that_hold_for_both_laws",
        "tests/test_scenario_checks.py::test_random_atc_at_ten_thousand_aircraft",
        "tests/test_schedule.py::test_schedule_spaces_and_features_are_bounded",
        "tests/test_schedule.py::test_train_schedule_saves_config_and_loads",
        "tests/test_schedule_mvp_params.py::test_batched_schedule_model_with_choice_zero_scores_as_mvp",
        "tests/test_schedule_mvp_params.py::test_constant_choice_is_the_plain_resolver",
        "tests/test_schedule_mvp_params.py::test_evaluate_seeds_takes_the_batched_path_for_schedules",
        "tests/test_schedule_mvp_params.py::test_random_choices_on_flows_run_and_count",
        "tests/test_schedule_mvp_params.py::test_sequential_path_on_flows_scores_as_mvp",
        "tests/test_scoreboard.py::test_make_scoreboard_script_is_rerunnable",
        "tests/test_scoreboard.py::test_scoreboard_markdown_and_unknown_baseline",
        "tests/test_sim.py::test_copy_b_equals_single_env",
        "tests/test_sim.py::test_sparse_path_batched_equals_single",
        "tests/test_surveillance.py::test_mvp_ordered_pairs_with_a_true_picture_match_the_unordered_path",
        "tests/test_surveillance.py::test_perfect_is_bit_identical_to_before",
        "tests/test_surveillance.py::test_picture_invariants",
        "tests/test_surveillance.py::test_scoring_uses_the_truth",
        "tests/test_surveillance.py::test_single_env_path_reads_the_picture_like_the_batch",
        "tests/test_torchrl.py::test_auto_reset_after_the_last_aircraft",
        "tests/test_torchrl.py::test_batched_env_random_policy_rollout",
        "tests/test_torchrl.py::test_batched_env_specs_partial_resets_and_copies_equal_single_envs",
        "tests/test_torchrl.py::test_flows_batched_env_copies_equal_single_envs",
        "tests/test_torchrl.py::test_flows_native_env_slot_episodes",
        "tests/test_torchrl.py::test_flows_render_every_copy",
        "tests/test_torchrl.py::test_native_env_in_a_serial_batch",
        "tests/test_torchrl.py::test_native_env_specs_and_same_data_as_the_wrapper",
        "tests/test_torchrl.py::test_random_policy_rollout_has_finite_data",
        "tests/test_torchrl.py::test_render_rgb_array",
        "tests/test_torchrl.py::test_safety_info_arrivals_and_truncation_staggered",
        "tests/test_torchrl.py::test_safety_info_los_and_collision_head_on",
        "tests/test_torchrl.py::test_staggered_arrivals_rollout_350_steps",
        "tests/test_torchrl.py::test_torchrl_ppo_example_runs",
        "tests/test_training.py::test_cli_helpers",
        "tests/test_training.py::test_interrupt_and_resume",
        "tests/test_training.py::test_scenario_object_round_trip",
        "tests/test_training.py::test_seeded_training_is_reproducible",
        "tests/test_training.py::test_select_best_checkpoint",
        "tests/test_training.py::test_select_from_the_runs_own_evaluation_log",
        "tests/test_training.py::test_train_save_load_evaluate",
        "tests/test_training.py::test_vecenv_seeding_reproducible",
    }
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.nodeid.split("[")[0] in SLOW:
            item.add_marker(pytest.mark.slow)


@pytest.fixture
def make_env() -> Iterator[Callable[..., nfair_env.NfairParallelEnv]]:
    """Factory of PettingZoo envs, ``make_env(scenario="paper5", **kwargs)``; each is closed after the test."""
    made: list[nfair_env.NfairParallelEnv] = []

    def make(scenario: Any = "paper5", **kwargs: Any) -> nfair_env.NfairParallelEnv:
        env = nfair_env.parallel_env(scenario=scenario, **kwargs)
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()


@pytest.fixture
def paper_env(make_env) -> nfair_env.NfairParallelEnv:
    """The paper's five aircraft (``paper5``), reset with seed 0."""
    env = make_env("paper5")
    env.reset(seed=0)
    return env


@pytest.fixture
def atc_env(make_env) -> nfair_env.NfairParallelEnv:
    """Five aircraft of ``random_atc`` (SI units), reset with seed 0."""
    env = make_env("random_atc", n_aircraft=5)
    env.reset(seed=0)
    return env


@pytest.fixture
def head_on_env(make_env) -> nfair_env.NfairParallelEnv:
    """Two aircraft flying at each other (``head_on``, normalised frame), reset with seed 0."""
    env = make_env("head_on")
    env.reset(seed=0)
    return env


@pytest.fixture
def make_vector_env() -> Callable[..., nfair_env.NfairVectorEnv]:
    """Factory of batched envs, ``make_vector_env(scenario, num_envs, **kwargs)``."""

    def make(scenario: Any = "paper5", num_envs: int = 2, **kwargs: Any) -> nfair_env.NfairVectorEnv:
        return nfair_env.vector_env(scenario, num_envs=num_envs, **kwargs)

    return make
