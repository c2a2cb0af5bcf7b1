"""The HTTP API: one router per resource; routes validate, call one function, return a schema."""

from . import (analyses, capture, checks, compare, coverage, health, images, previews, projects, result_routes, rigs,
               schema, sessions, simulations)

ROUTERS = [health.router, projects.router, sessions.router, images.router, previews.router, coverage.router,
           analyses.router, result_routes.router, rigs.router, checks.router, compare.router, schema.router,
           simulations.router, capture.router]
