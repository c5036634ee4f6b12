---
apiVersion: "batch/v1"
kind: "Job"
metadata:
  name: "zswarm-kube100-router"
  labels:
    "app.kubernetes.io/name": "zswarm"
    "app.kubernetes.io/instance": "kube100"
    "app.kubernetes.io/version": "0.1.0"
    "app.kubernetes.io/part-of": "zswarm"
    "app.kubernetes.io/managed-by": "zswarm-kube"
    "zswarm/run": "kube100"
    "app.kubernetes.io/component": "router"
spec:
  ttlSecondsAfterFinished: 86400
  activeDeadlineSeconds: 4620
  backoffLimit: 3
  podFailurePolicy:
    rules:
      - action: "FailJob"
        onExitCodes:
          containerName: "router"
          operator: "In"
          values:
            - 2
      - action: "Ignore"
        onPodConditions:
          - type: "DisruptionTarget"
  template:
    metadata:
      labels:
        "app.kubernetes.io/name": "zswarm"
        "app.kubernetes.io/instance": "kube100"
        "app.kubernetes.io/version": "0.1.0"
        "app.kubernetes.io/part-of": "zswarm"
        "app.kubernetes.io/managed-by": "zswarm-kube"
        "zswarm/run": "kube100"
        "app.kubernetes.io/component": "router"
    spec:
      restartPolicy: "Never"
      serviceAccountName: "zswarm-kube100"
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: "RuntimeDefault"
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
              value: "tcp/zswarm-kube100-router:7447"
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
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop:
                - "ALL"
            runAsNonRoot: true
            runAsUser: 10001
            runAsGroup: 10001
---
apiVersion: "v1"
kind: "Service"
metadata:
  name: "zswarm-kube100-router"
  labels:
    "app.kubernetes.io/name": "zswarm"
    "app.kubernetes.io/instance": "kube100"
    "app.kubernetes.io/version": "0.1.0"
    "app.kubernetes.io/part-of": "zswarm"
    "app.kubernetes.io/managed-by": "zswarm-kube"
    "zswarm/run": "kube100"
    "app.kubernetes.io/component": "router"
spec:
  selector:
    "app.kubernetes.io/name": "zswarm"
    "app.kubernetes.io/instance": "kube100"
    "app.kubernetes.io/component": "router"
  ports:
    - name: "zenoh"
      port: 7447
      targetPort: 7447
---
apiVersion: "networking.k8s.io/v1"
kind: "NetworkPolicy"
metadata:
  name: "zswarm-kube100-router"
  labels:
    "app.kubernetes.io/name": "zswarm"
    "app.kubernetes.io/instance": "kube100"
    "app.kubernetes.io/version": "0.1.0"
    "app.kubernetes.io/part-of": "zswarm"
    "app.kubernetes.io/managed-by": "zswarm-kube"
    "zswarm/run": "kube100"
    "app.kubernetes.io/component": "router"
spec:
  podSelector:
    matchLabels:
      "app.kubernetes.io/name": "zswarm"
      "app.kubernetes.io/instance": "kube100"
      "app.kubernetes.io/component": "router"
  policyTypes:
    - "Ingress"
  ingress:
    - from:
        - podSelector:
            matchLabels:
              "app.kubernetes.io/name": "zswarm"
              "app.kubernetes.io/instance": "kube100"
      ports:
        - protocol: "TCP"
          port: 7447
