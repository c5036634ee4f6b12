---
apiVersion: "batch/v1"
kind: "Job"
metadata:
  name: "zswarm-router"
  labels:
    "app.kubernetes.io/part-of": "zswarm"
    "zswarm/run": "kube100"
    "app.kubernetes.io/component": "router"
spec:
  backoffLimit: 3
  template:
    metadata:
      labels:
        "app.kubernetes.io/part-of": "zswarm"
        "zswarm/run": "kube100"
        "app.kubernetes.io/component": "router"
    spec:
      restartPolicy: "OnFailure"
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: "router"
          image: "zswarm-agent:latest"
          imagePullPolicy: "IfNotPresent"
          command:
            - "zswarm"
            - "router"
            - "--listen"
            - "tcp/0.0.0.0:7447"
            - "--exit-after-run"
            - "kube100"
          env:
            - name: "ZSWARM_RUN"
              value: "kube100"
            - name: "ZSWARM_CONNECT"
              value: "tcp/zswarm-router:7447"
            - name: "ZSWARM_HEARTBEAT"
              value: "/tmp/zswarm.heartbeat"
          ports:
            - containerPort: 7447
              name: "zenoh"
          readinessProbe:
            tcpSocket:
              port: 7447
            periodSeconds: 5
          resources:
            requests:
              cpu: "100m"
              memory: "64Mi"
            limits:
              memory: "256Mi"
---
apiVersion: "v1"
kind: "Service"
metadata:
  name: "zswarm-router"
  labels:
    "app.kubernetes.io/part-of": "zswarm"
    "zswarm/run": "kube100"
    "app.kubernetes.io/component": "router"
spec:
  selector:
    "app.kubernetes.io/component": "router"
    "zswarm/run": "kube100"
  ports:
    - name: "zenoh"
      port: 7447
      targetPort: 7447
