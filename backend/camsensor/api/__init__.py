"""The HTTP API: one router per resource; routes validate, call one function, return a schema."""

from . import (analyses, compare, coverage, health, images, previews, projects, results, rigs, schema, sessions,
               simulations)

ROUTERS = [health.router, projects.router, sessions.router, images.router, previews.router, coverage.router,
           analyses.router, results.router, rigs.router, compare.router, schema.router, simulations.router]
