"""Pictures: Open3D offscreen renders (software Vulkan, matplotlib fallback), plots, the viewer.

Nothing here is imported by `import workbench`; each module imports Open3D/matplotlib lazily.
"""

__all__: list[str] = []
