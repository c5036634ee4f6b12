---
apiVersion: "batch/v1"
kind: "Job"
metadata:
  name: "zswarm-agent"
  labels:
    "app.kubernetes.io/part-of": "zswarm"
    "zswarm/run": "kube100"
    "app.kubernetes.io/component": "agent"
spec:
  completionMode: "Indexed"
  completions: 100
  parallelism: 100
  backoffLimit: 100
  template:
    metadata:
      labels:
        "app.kubernetes.io/part-of": "zswarm"
        "zswarm/run": "kube100"
        "app.kubernetes.io/component": "agent"
    spec:
      restartPolicy: "OnFailure"
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: "agent"
          image: "zswarm-agent:latest"
          imagePullPolicy: "IfNotPresent"
          env:
            - name: "ZSWARM_RUN"
              value: "kube100"
            - name: "ZSWARM_CONNECT"
              value: "tcp/zswarm-router:7447"
            - name: "ZSWARM_HEARTBEAT"
              value: "/tmp/zswarm.heartbeat"
          livenessProbe:
            exec:
              command:
                - "sh"
                - "-c"
                - "test \"$(( $(date +%s) - $(stat -c %Y /tmp/zswarm.heartbeat 2>/dev/null || echo 0) ))\" -lt 15"
            initialDelaySeconds: 60
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          resources:
            requests:
              cpu: "25m"
              memory: "64Mi"
            limits:
              memory: "160Mi"
