"""Every case of the job service's round in the corpus (corpus.CASES, from dask_pickled_result on) has
its test, and every test named here exists: the outcomes corpus.py documents are the ones asserted."""

from __future__ import annotations

import re
from pathlib import Path

import corpus

TESTS = Path(__file__).resolve().parents[1]
SERVICE_CASE_TESTS = {
    "dask_pickled_result": ("dask/test_dask_trust.py", "test_a_hostile_worker_gets_no_code_run_here_and_its_progress_is_checked"),
    "dask_hostile_progress": ("dask/test_dask_trust.py", "test_hostile_progress_events_do_not_fail_a_simulation"),
    "dask_plain_tcp": ("dask/test_dask_trust.py", "test_serve_refuses_a_plain_scheduler_off_loopback_in_one_line"),
    "dask_tls_no_certificate": ("dask/test_dask_trust.py",
                                "test_a_tls_cluster_runs_analyses_and_admits_no_one_without_a_certificate"),
    "health_scheduler_address": ("dask/test_dask_executor.py",
                                 "test_health_reports_the_dask_executor_and_its_workers_but_not_its_address"),
    "dask_scheduler_hung": ("dask/test_dask_trust.py", "test_a_hung_scheduler_holds_no_request"),
    "dask_no_scheduler_preview": ("dask/test_dask_trust.py", "test_no_scheduler_is_a_503_for_previews_with_the_reason"),
    "dask_previews_without_data_dir": ("dask/test_dask_trust.py",
                                       "test_previews_render_on_workers_that_do_not_see_the_data_dir"),
    "decode_never_ends": ("hardening/test_waits.py",
                          "test_a_detection_that_never_ends_fails_that_image_and_the_analysis_goes_on"),
    "dask_render_never_ends": ("dask/test_dask_trust.py", "test_the_watchdog_ends_a_dask_worker_whose_render_never_ends"),
    "dask_image_kills_worker": ("dask/test_dask_trust.py", "test_an_image_that_kills_its_dask_worker_fails_alone"),
    "preview_never_renders": ("hardening/test_waits.py",
                              "test_a_preview_that_never_renders_is_a_422_at_its_limit_and_the_server_answers_meanwhile"),
    "previews_flood": ("hardening/test_waits.py", "test_previews_beyond_the_preview_queue_get_a_503_with_retry_after"),
    "previews_concurrent": ("hardening/test_derived_files.py", "test_thirty_requests_for_one_preview_render_it_once"),
    "preview_orphans": ("hardening/test_derived_files.py", "test_previews_go_with_their_image_session_and_project"),
    "preview_leftovers": ("hardening/test_derived_files.py",
                          "test_previews_and_temp_files_no_row_refers_to_are_swept_at_start"),
    "preview_quota": ("hardening/test_derived_files.py", "test_previews_count_in_the_project_quota"),
    "preview_disk_full": ("hardening/test_derived_files.py",
                          "test_a_preview_on_a_full_disk_is_a_507_and_leaves_nothing_behind"),
    "if_none_match_forms": ("hardening/test_derived_files.py", "test_if_none_match_takes_weak_tags_lists_and_star"),
    "compare_same_names": ("api/test_compare_and_schema.py",
                           "test_compare_pairs_photos_by_content_not_by_name_and_runs_in_a_worker"),
}


def test_every_service_case_has_its_test():
    ids = [c.id for c in corpus.CASES]
    section = ids[ids.index("dask_pickled_result"):]
    assert section == list(SERVICE_CASE_TESTS)
    for case, (path, name) in SERVICE_CASE_TESTS.items():
        assert re.search(rf"^def {name}\(", (TESTS / path).read_text(), re.M), f"{case}: no {name} in {path}"
