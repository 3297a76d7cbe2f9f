"""Deployment: certificates, access control, compose files and the swarm runner."""
