"""What routes get injected: the settings, the store, a connection, the job runner, the previews.

The first four only read app.state: async, so FastAPI runs them inline instead of on its thread
pool (a thread hop per dependency per request)."""

from __future__ import annotations

import sqlite3
from typing import Annotated
from collections.abc import Iterator

from fastapi import Depends, Request

from ..service.jobs import JobRunner
from ..service.previews import Previews
from ..settings import Settings
from ..store import Store


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_store(request: Request) -> Store:
    return request.app.state.store


async def get_runner(request: Request) -> JobRunner:
    return request.app.state.runner


async def get_previews(request: Request) -> Previews:
    return request.app.state.previews


def get_conn(request: Request) -> Iterator[sqlite3.Connection]:
    with request.app.state.store.connect() as conn:
        yield conn


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[Store, Depends(get_store)]
RunnerDep = Annotated[JobRunner, Depends(get_runner)]
PreviewsDep = Annotated[Previews, Depends(get_previews)]
Conn = Annotated[sqlite3.Connection, Depends(get_conn)]
