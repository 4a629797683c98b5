import * as THREE from "three";

/** An orbit/pan/zoom camera rig around a target, with world +Y up. */
export class Orbit {
  readonly target = new THREE.Vector3();
  distance = 3;
  yaw = 0.6;
  pitch = 0.3;
  /** Radius of the framed model (bounds the far plane). */
  radius = 1;

  constructor(readonly camera: THREE.PerspectiveCamera) {}

  /** Frames a sphere of `radius` around `center` so that it fills the view (any scale). */
  frame(center: THREE.Vector3, radius: number): void {
    this.target.copy(center);
    this.radius = Math.max(radius, 1e-30);
    const half = THREE.MathUtils.degToRad(this.camera.fov) / 2;
    const aspect = Math.min(this.camera.aspect || 1, 1);
    // Fit the smaller of the two half-angles.
    const fit = Math.min(half, Math.atan(Math.tan(half) * aspect));
    this.distance = (this.radius / Math.sin(fit)) * 1.05;
    this.apply();
  }

  rotate(dxPx: number, dyPx: number): void {
    this.yaw -= dxPx * 0.008;
    this.pitch = THREE.MathUtils.clamp(this.pitch + dyPx * 0.008, -1.55, 1.55);
    this.apply();
  }

  pan(dxPx: number, dyPx: number, heightPx: number): void {
    const half = THREE.MathUtils.degToRad(this.camera.fov) / 2;
    const perPx = (2 * this.distance * Math.tan(half)) / heightPx;
    const right = new THREE.Vector3().setFromMatrixColumn(this.camera.matrix, 0);
    const up = new THREE.Vector3().setFromMatrixColumn(this.camera.matrix, 1);
    this.target.addScaledVector(right, -dxPx * perPx).addScaledVector(up, dyPx * perPx);
    this.apply();
  }

  zoom(factor: number): void {
    this.distance = THREE.MathUtils.clamp(this.distance * factor, this.radius * 1e-4, this.radius * 1e4);
    this.apply();
  }

  apply(): void {
    const c = Math.cos(this.pitch);
    const dir = new THREE.Vector3(c * Math.sin(this.yaw), Math.sin(this.pitch), c * Math.cos(this.yaw));
    this.camera.position.copy(this.target).addScaledVector(dir, this.distance);
    this.camera.up.set(0, 1, 0);
    this.camera.lookAt(this.target);
    // Clip planes follow the camera and the model's size, and the projection is rebuilt
    // (without it the GPU keeps clipping at the previous planes: an empty first frame).
    this.camera.near = Math.max(this.distance - 2 * this.radius, this.distance * 1e-3);
    this.camera.far = this.distance + 4 * this.radius;
    this.camera.updateProjectionMatrix();
    this.camera.updateMatrixWorld();
  }
}
