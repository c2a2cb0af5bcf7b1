"""What a previous server left unfinished, put right at start: jobs become `interrupted`, temporary
files go, and so do image and preview files no row refers to (a crash between a file and its row)."""

from __future__ import annotations

import logging

from . import Store, repo, simulations

log = logging.getLogger("camsensor")


def recover(store: Store) -> None:
    store.files.clean_temp()
    with store.connect() as conn:
        ids = repo.interrupt_unfinished(conn)
        sim_ids = simulations.interrupt_unfinished(conn)
        orphans = store.files.remove_orphans(repo.all_file_names(conn))
        previews = store.files.previews.remove_orphans(conn)
    if ids:
        log.warning("marked %d unfinished analyses as interrupted: %s", len(ids), ids)
    if sim_ids:
        log.warning("marked %d unfinished simulations as interrupted: %s", len(sim_ids), sim_ids)
    if orphans:
        log.warning("removed %d image files no database row refers to", orphans)
    if previews:
        log.warning("removed %d preview files no database row refers to", previews)
