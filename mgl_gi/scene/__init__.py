"""Scene model (plain dataclasses), TOML loading with validation, and feature detection."""
from .model import (Scene, RenderSettings, Camera, CameraKey, CameraState, Material, Environment,
                    Sphere, Box, Plane, Quad, Torus, Mandelbulb, Mesh, QuadLight, PointLight, SunLight)
from .load import load_scene, scene_from_dict, scene_warnings
from .build import scene_from_trimesh
from .features import SceneFeatures, scene_features

__all__ = ["Scene", "RenderSettings", "Camera", "CameraKey", "CameraState", "Material", "Environment",
           "Sphere", "Box", "Plane", "Quad", "Torus", "Mandelbulb", "Mesh", "QuadLight", "PointLight",
           "SunLight", "load_scene", "scene_from_dict", "scene_from_trimesh", "scene_warnings", "SceneFeatures", "scene_features"]
