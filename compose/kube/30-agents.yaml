---
apiVersion: "v1"
kind: "Service"
metadata:
  name: "agent"
  labels:
    "app.kubernetes.io/part-of": "zswarm"
    "zswarm/run": "kube100"
    "app.kubernetes.io/component": "agent"
spec:
  clusterIP: "None"
  selector:
    "app.kubernetes.io/component": "agent"
    "zswarm/run": "kube100"
---
apiVersion: "apps/v1"
kind: "StatefulSet"
metadata:
  name: "agent"
  labels:
    "app.kubernetes.io/part-of": "zswarm"
    "zswarm/run": "kube100"
    "app.kubernetes.io/component": "agent"
spec:
  serviceName: "agent"
  replicas: 100
  podManagementPolicy: "Parallel"
  selector:
    matchLabels:
      "app.kubernetes.io/component": "agent"
      "zswarm/run": "kube100"
  template:
    metadata:
      labels:
        "app.kubernetes.io/part-of": "zswarm"
        "zswarm/run": "kube100"
        "app.kubernetes.io/component": "agent"
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: "agent"
          image: "zswarm-agent:latest"
          imagePullPolicy: "IfNotPresent"
          env:
            - name: "ZSWARM_RUN"
              value: "kube100"
            - name: "ZSWARM_CONNECT"
              value: "tcp/zswarm-router:7447"
          readinessProbe:
            exec:
              command:
                - "zswarm"
                - "health"
                - "--timeout"
                - "5"
            initialDelaySeconds: 10
            periodSeconds: 10
            timeoutSeconds: 8
          livenessProbe:
            exec:
              command:
                - "zswarm"
                - "health"
                - "--timeout"
                - "5"
            initialDelaySeconds: 60
            periodSeconds: 10
            timeoutSeconds: 8
          resources:
            requests:
              cpu: "50m"
              memory: "48Mi"
            limits:
              memory: "128Mi"
