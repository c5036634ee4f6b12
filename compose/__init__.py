"""Deployment files: the compose and Kubernetes generators (``zswarm compose``, ``zswarm
kube``) beside the Dockerfile and the stock configurations they use (compose/README.md).
"""
