---
apiVersion: "v1"
kind: "ConfigMap"
metadata:
  name: "zswarm-kube100-scenario"
  labels:
    "app.kubernetes.io/name": "zswarm"
    "app.kubernetes.io/instance": "kube100"
    "app.kubernetes.io/version": "0.1.0"
    "app.kubernetes.io/part-of": "zswarm"
    "app.kubernetes.io/managed-by": "zswarm-kube"
    "zswarm/run": "kube100"
    "app.kubernetes.io/component": "scenario"
data:
  "scenario.json": "{\n  \"name\": \"\",\n  \"description\": \"\",\n  \"agents\": 100,\n  \"seed\": 1,\n  \"mode\": \"3d\",\n  \"pace\": \"lockstep\",\n  \"sensing\": \"gnss\",\n  \"duration_s\": 1200.0,\n  \"hover_s\": 10.0,\n  \"takeoff_altitude_m\": 3.0,\n  \"takeoff_timeout_s\": 30.0,\n  \"control_hz\": 5.0,\n  \"physics_hz\": 100.0,\n  \"radio_hz\": 1.0,\n  \"control_phases\": \"seeded\",\n  \"control_latency_s\": 0.01,\n  \"reference_deadline_s\": 0.2,\n  \"comms\": \"medium\",\n  \"external_control\": [],\n  \"terrain\": {\n    \"extent_m\": 400.0,\n    \"resolution_m\": 1.0,\n    \"dune_height_m\": 2.5,\n    \"seed\": 1\n  },\n  \"arena\": {\n    \"polygon_m\": [\n      [\n        -86.9,\n        22.1\n      ],\n      [\n        60.6,\n        80.3\n      ],\n      [\n        92.8,\n        -20.7\n      ],\n      [\n        -66.5,\n        -81.7\n      ]\n    ]\n  },\n  \"start\": {\n    \"spacing_m\": 6.0,\n    \"jitter_m\": 0.5,\n    \"heading_rad\": null,\n    \"heading_spread_deg\": 15.0\n  },\n  \"tracker\": {\n    \"speed_mps\": 1.0,\n    \"accel_mps2\": 0.5,\n    \"vertical_speed_mps\": 1.0,\n    \"vertical_accel_mps2\": 1.0,\n    \"heading_rate_radps\": 0.5,\n    \"heading_accel_radps2\": 0.5,\n    \"jerk_mps3\": 20.0,\n    \"vertical_jerk_mps3\": 2.0,\n    \"heading_jerk_radps3\": 10.0,\n    \"response\": \"mpc\",\n    \"position_gain_per_s\": 1.07,\n    \"heading_gain_per_s\": 1.1,\n    \"avoidance\": true,\n    \"avoidance_radius_m\": 2.5,\n    \"avoidance_altitude_threshold_m\": 2.9,\n    \"avoidance_correction_m\": 3.0,\n    \"avoidance_timeout_s\": 2.0,\n    \"avoidance_rate_hz\": 2.0\n  },\n  \"gnss\": {\n    \"sigma\": 0.75,\n    \"common_sigma\": 0.0,\n    \"tau\": 10.0,\n    \"common_tau\": 300.0,\n    \"vertical_ratio\": 0.0,\n    \"heading_sigma_deg\": 1.0\n  },\n  \"rangefinder\": {\n    \"sigma\": 0.02,\n    \"max_range\": 40.0\n  },\n  \"wind\": {\n    \"speed\": 2.5,\n    \"direction_deg\": null,\n    \"gust_intensity\": 0.2,\n    \"length_scale\": 36.0\n  },\n  \"wifi\": {\n    \"delay_ms\": 0.0,\n    \"jitter_ms\": 0.0,\n    \"loss\": 0.0,\n    \"range_m\": 100.0,\n    \"distance_loss_ref_m\": 80.0,\n    \"burst\": {\n      \"p_enter\": 0.0,\n      \"p_exit\": 1.0,\n      \"loss_bad\": 1.0,\n      \"loss_good\": 0.0\n    },\n    \"partitions\": []\n  },\n  \"uvdar\": {\n    \"cameras_deg\": [\n      70.0,\n      -70.0\n    ],\n    \"hfov_deg\": 180.0,\n    \"vfov_deg\": 115.0,\n    \"max_range\": 15.0,\n    \"led_cone_deg\": 120.0,\n    \"pixel_noise\": 2.0,\n    \"focal_px_per_rad\": 240.0,\n    \"led_baseline\": 0.49,\n    \"min_separation_px\": 3.0,\n    \"range_noise_scale\": 1.0,\n    \"decode_s\": 0.3,\n    \"track_timeout_s\": 3.0,\n    \"rate_hz\": 10.0,\n    \"d_guess\": 6.0,\n    \"range_model\": \"uvdar_sim\",\n    \"led_pair_m\": 0.346,\n    \"latency_s\": 0.1,\n    \"id_swap_rate\": 0.0,\n    \"bias_range_rel\": 0.0,\n    \"bias_bearing_deg\": 0.0,\n    \"false_rate_hz\": 0.0,\n    \"filter\": \"kalman\"\n  },\n  \"sensors\": {},\n  \"lockstep\": {\n    \"tick_timeout_s\": 2.0,\n    \"startup_timeout_s\": 90.0\n  },\n  \"failsafe\": {\n    \"reference_timeout_s\": 1.0,\n    \"land_after_s\": 5.0,\n    \"ceiling_above_takeoff_m\": 25.0\n  },\n  \"faults\": [],\n  \"record\": true,\n  \"flocking\": {\n    \"b_s\": 0.3,\n    \"kappa1\": 0.5,\n    \"kappa2\": 0.2,\n    \"kappa3\": 0.1,\n    \"alpha\": 2.0,\n    \"epsilon\": 6.0,\n    \"d_des\": 6.0,\n    \"lam\": 1.8,\n    \"gamma\": 0.95,\n    \"h_limit\": 2.0,\n    \"d_lim\": 10.8,\n    \"heading_law\": \"fixed\",\n    \"vertical\": \"height\",\n    \"altitude_law_2d\": \"paper\",\n    \"dz_3d_m\": 1.0\n  },\n  \"controller\": {\n    \"name\": \"zswarm.agent.flocking:ProximalFlocking\",\n    \"params\": {}\n  },\n  \"run_id\": \"kube100\",\n  \"endpoint\": \"\",\n  \"view_url\": null\n}\n"
---
apiVersion: "v1"
kind: "ServiceAccount"
metadata:
  name: "zswarm-kube100"
  labels:
    "app.kubernetes.io/name": "zswarm"
    "app.kubernetes.io/instance": "kube100"
    "app.kubernetes.io/version": "0.1.0"
    "app.kubernetes.io/part-of": "zswarm"
    "app.kubernetes.io/managed-by": "zswarm-kube"
    "zswarm/run": "kube100"
    "app.kubernetes.io/component": "serviceaccount"
automountServiceAccountToken: false
---
apiVersion: "v1"
kind: "PersistentVolumeClaim"
metadata:
  name: "zswarm-kube100-runs"
  labels:
    "app.kubernetes.io/name": "zswarm"
    "app.kubernetes.io/instance": "kube100"
    "app.kubernetes.io/version": "0.1.0"
    "app.kubernetes.io/part-of": "zswarm"
    "app.kubernetes.io/managed-by": "zswarm-kube"
    "zswarm/run": "kube100"
    "app.kubernetes.io/component": "runs"
spec:
  accessModes:
    - "ReadWriteMany"
  resources:
    requests:
      storage: "1Gi"
