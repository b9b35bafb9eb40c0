"""Test support shared by every test folder: real routers, real service processes, a typed bus."""
