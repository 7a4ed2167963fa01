"""The driving world: SUMO towns and background demand (towns.py, demand.py), the libsumo session,
the ego's own dynamics, and the world that ties them together. libsumo is imported only inside
functions so that importing this package stays cheap."""
