"""Subcategory-aware Active Shape Model: topology, templates, CAD import, learning, visibility."""
