// The cell in 3D: both arms from the URDF (its collision geometry: it has no visuals), grippers at
// their widths, table, torso, the parts at their poses, the wrist force as an arrow at each TCP,
// the TCP frames, the held part's target during an insertion and, in mirror mode, the twin's arms
// over the real ones. World frame as the server's: metres, z up. Renders only when something changed.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { STLLoader } from 'three/addons/loaders/STLLoader.js';
import URDFLoader from 'urdf-loader';

const ARM_COLOURS = { left: 0x7f9fbf, right: 0xbf9f7f };
const FORCE_ARROW_M_PER_N = 0.005;  // 40 N draws 0.2 m
const FORCE_ARROW_MAX_M = 0.25;

function setPose(object, pose) {
  object.position.set(pose.p[0], pose.p[1], pose.p[2]);
  object.quaternion.set(pose.q[0], pose.q[1], pose.q[2], pose.q[3]);
}

function quaternion(pose) {
  return new THREE.Quaternion(pose.q[0], pose.q[1], pose.q[2], pose.q[3]);
}

// "manifold_assembly" -> "manifold": the part library's folder.
function assemblyOf(partName) {
  return partName.replace(/_(mating|assembly)$/, '');
}

export class CellView {
  constructor(canvas) {
    this.canvas = canvas;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: false, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(1);  // software WebGL on a small machine: one sample per pixel
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xf0f0f0);
    this.camera = new THREE.PerspectiveCamera(45, 1, 0.01, 20);
    this.camera.up.set(0, 0, 1);
    this.camera.position.set(1.9, -0.7, 1.85);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.target.set(0.3, 0, 1.25);
    this.controls.update();
    this.controls.addEventListener('change', () => this.requestRender());
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x808080, 2.0));
    const sun = new THREE.DirectionalLight(0xffffff, 1.5);
    sun.position.set(1, -1, 3);
    this.scene.add(sun);
    this.arms = new Map();  // name -> {arm, robot, tcpFrame, arrow, twin, sensorInTcp, joints}
    this.parts = new Map();  // name -> Object3D
    this.partsWanted = new Set();
    this.meshAssemblies = new Set();  // assemblies of the part library: their parts have STL meshes
    this.stlLoader = new STLLoader();
    this.target = new THREE.AxesHelper(0.04);
    this.target.visible = false;
    this.scene.add(this.target);
    this.framesRendered = 0;
    this.frameTimes = [];
    this.renderPending = false;
    this.lastStateReceivedAt = null;
    this.latencies = [];  // ms from a state message's arrival to the frame that drew it
    new ResizeObserver(() => this.resize()).observe(canvas);
    this.resize();
  }

  resize() {
    const w = this.canvas.clientWidth || 640;
    const h = this.canvas.clientHeight || 480;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.requestRender();
  }

  // Builds the static cell from `cell.describe` and the URDF's text.
  build(describe, urdfText) {
    this.meshAssemblies = new Set(describe.assemblies || []);
    const table = describe.table;
    const thickness = 0.04;
    const tableMesh = new THREE.Mesh(new THREE.BoxGeometry(table.size[0], table.size[1], thickness),
      new THREE.MeshLambertMaterial({ color: 0xc8b89a }));
    setPose(tableMesh, table.top);
    tableMesh.translateZ(-thickness / 2);
    this.scene.add(tableMesh);
    for (const fixture of describe.fixtures || []) {
      const box = new THREE.Mesh(new THREE.BoxGeometry(...fixture.size),
        new THREE.MeshLambertMaterial({ color: 0x9a9a9a }));
      setPose(box, fixture.pose);
      this.scene.add(box);
    }
    this.urdfText = urdfText;
    for (const arm of describe.arms) {
      const robot = this.addRobot(arm, new THREE.MeshLambertMaterial({ color: ARM_COLOURS[arm.name] ?? 0xaaaaaa }));
      const tcpFrame = new THREE.AxesHelper(0.05);
      this.scene.add(tcpFrame);
      const arrow = new THREE.ArrowHelper(new THREE.Vector3(0, 0, 1), new THREE.Vector3(), 0.01, 0xd01010);
      arrow.visible = false;
      this.scene.add(arrow);
      const sensorInTcp = quaternion(arm.frames.T_flange_tcp).invert().multiply(quaternion(arm.frames.T_flange_sensor));
      this.arms.set(arm.name, { arm, robot, tcpFrame, arrow, twin: null, sensorInTcp, joints: arm.joints });
    }
    this.requestRender();
  }

  // One UR3 from the URDF at the arm's base, drawn with `material`.
  addRobot(arm, material) {
    const loader = new URDFLoader();
    loader.parseCollision = true;
    loader.parseVisual = false;
    const robot = loader.parse(this.urdfText);
    robot.traverse((o) => {
      if (o.isMesh) o.material = material;
      o.visible = true;
    });
    const base = new THREE.Group();
    setPose(base, arm.frames.T_world_base);
    base.add(robot);
    this.scene.add(base);
    return robot;
  }

  // Mirror mode: the twin's arm, translucent, over the real one.
  showTwin(a, q) {
    if (!a.twin) {
      a.twin = this.addRobot(a.arm, new THREE.MeshBasicMaterial({
        color: 0x20c020, transparent: true, opacity: 0.35, depthWrite: false,
      }));
    }
    a.joints.forEach((joint, i) => a.twin.setJointValue(joint, q[i]));
  }

  // The twin's gripper in mirror mode follows the real one's width (the mirror state has no
  // width of its own: the twin's gripper is driven with the real one's commands).
  static setFingers(robot, width) {
    robot.setJointValue('finger_joint', width / 2);
    robot.setJointValue('right_finger_joint', width / 2);
  }

  jointCount(arm) {
    const a = this.arms.get(arm);
    if (!a) return 0;
    return Object.values(a.robot.joints).filter((j) => j.jointType === 'revolute' || j.jointType === 'continuous').length;
  }

  // The arm's joint angles as drawn, in the server's joint order.
  drawnJointAngles(arm) {
    const a = this.arms.get(arm);
    return a ? a.joints.map((name) => a.robot.joints[name].angle) : [];
  }

  // Applies one `cell.state` sample.
  applyState(state, receivedAt) {
    for (const [name, s] of Object.entries(state.arms || {})) {
      const a = this.arms.get(name);
      if (!a) continue;
      a.joints.forEach((joint, i) => a.robot.setJointValue(joint, s.q[i]));
      CellView.setFingers(a.robot, s.gripper.width_m);
      setPose(a.tcpFrame, s.tcp);
      const force = new THREE.Vector3(s.wrench[0], s.wrench[1], s.wrench[2])
        .applyQuaternion(a.sensorInTcp).applyQuaternion(quaternion(s.tcp));
      const magnitude = force.length();
      a.arrow.visible = magnitude > 0.5;
      if (a.arrow.visible) {
        a.arrow.position.copy(a.tcpFrame.position);
        a.arrow.setDirection(force.clone().normalize());
        const length = Math.min(FORCE_ARROW_MAX_M, magnitude * FORCE_ARROW_M_PER_N);
        a.arrow.setLength(length, Math.min(0.03, length * 0.3), Math.min(0.015, length * 0.15));
      }
      const mirror = state.mirror && state.mirror.arms && state.mirror.arms[name];
      if (mirror && mirror.twin_q) {
        this.showTwin(a, mirror.twin_q);
        CellView.setFingers(a.twin, s.gripper.width_m);
      }
    }
    this.syncParts(state.parts || {});
    this.lastStateReceivedAt = receivedAt;
    this.requestRender();
  }

  syncParts(poses) {
    for (const [name, object] of this.parts) {
      if (!(name in poses)) {
        this.scene.remove(object);
        object.geometry.dispose();
        object.material.dispose();
        this.parts.delete(name);
        this.partsWanted.delete(name);
      }
    }
    for (const [name, pose] of Object.entries(poses)) {
      const object = this.parts.get(name);
      if (object) setPose(object, pose);
      else if (!this.partsWanted.has(name)) this.loadPart(name, pose);
    }
  }

  loadPart(name, pose) {
    this.partsWanted.add(name);
    const colour = name.endsWith('_mating') ? 0x3070d0 : 0x40a040;
    const material = new THREE.MeshLambertMaterial({ color: colour });
    const place = (geometry) => {
      if (!this.partsWanted.has(name) || this.parts.has(name)) return;
      const mesh = new THREE.Mesh(geometry, material);
      setPose(mesh, pose);
      this.parts.set(name, mesh);
      this.scene.add(mesh);
      this.requestRender();
    };
    const box = () => place(new THREE.BoxGeometry(0.02, 0.02, 0.02));
    // The twin's test parts (the square peg and its block) have no mesh: a box marks them.
    if (!this.meshAssemblies.has(assemblyOf(name))) return box();
    this.stlLoader.load(`/assets/parts/${assemblyOf(name)}/${name}.stl`, place, undefined, box);
  }

  // The held part's target pose during an insertion (null hides it).
  setTarget(pose) {
    this.target.visible = Boolean(pose);
    if (pose) setPose(this.target, pose);
    this.requestRender();
  }

  requestRender() {
    if (this.renderPending) return;
    this.renderPending = true;
    requestAnimationFrame((now) => this.render(now));
  }

  render(now) {
    this.renderPending = false;
    this.renderer.render(this.scene, this.camera);
    this.framesRendered++;
    this.frameTimes.push(now);
    while (this.frameTimes.length && this.frameTimes[0] < now - 1000) this.frameTimes.shift();
    if (this.lastStateReceivedAt !== null) {
      this.latencies.push(performance.now() - this.lastStateReceivedAt);
      if (this.latencies.length > 2000) this.latencies.shift();
      this.lastStateReceivedAt = null;
    }
  }

  fps() {
    return this.frameTimes.length;
  }

  webgl() {
    const gl = this.renderer.getContext();
    const info = gl.getExtension('WEBGL_debug_renderer_info');
    return {
      version: gl.getParameter(gl.VERSION),
      renderer: info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER),
    };
  }
}
