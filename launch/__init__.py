"""Starting and running a swarm: the launcher, process faults, readiness, the router,
``--auth``, the in-process runner and the Python API (launch/README.md).
"""
